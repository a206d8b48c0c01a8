// Identity of the API component.
#pragma once
namespace deltamap::api {
// The REST API major version this build serves ("v1").
const char* ApiVersion();
}  // namespace deltamap::api
