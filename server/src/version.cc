#include "deltamap/server/version.h"
namespace deltamap::server {
const char* Version() { return DELTAMAP_VERSION; }
}  // namespace deltamap::server
