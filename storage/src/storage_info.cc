#include "deltamap/storage/storage_info.h"
namespace deltamap::storage {
int StorageFormatVersion() { return 0; }  // 0 = no store yet
}  // namespace deltamap::storage
