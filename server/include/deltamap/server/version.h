// Build identity of deltamap.
#pragma once
namespace deltamap::server {
const char* Version();  // e.g. "0.1.0"
}  // namespace deltamap::server
