#include "deltamap/api/api_info.h"
namespace deltamap::api {
const char* ApiVersion() { return "v1"; }
}  // namespace deltamap::api
