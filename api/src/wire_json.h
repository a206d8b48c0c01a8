// JSON-level pieces of the wire codec, for the two api/ units that embed a
// wire object in a larger document (the persisted map record embeds the map
// config). Everything else uses the string-level functions of wire.h.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <string>

#include "deltamap/api/map_types.h"
#include "deltamap/base/status.h"

namespace deltamap::api::wire {

// Decoding: numbers as the doubles their text denotes.
using Json = nlohmann::json;
// Encoding: floats as float (about 9 significant digits), not 17-digit doubles.
using OJson = nlohmann::basic_json<std::map, std::vector, std::string, bool, std::int64_t, std::uint64_t, float>;

OJson MapConfigJson(const MapConfig& c);
// Overlays the fields present in `j` on *c; "dim" is required.
// kInvalidArgument names the first missing or mistyped field.
Status MapConfigFromJson(const Json& j, MapConfig* c);

// Typed field readers: absent fields leave *out unchanged; a present field
// of the wrong type or outside [lo, hi] is kInvalidArgument naming it.
Status ReadInt(const Json& j, const char* key, int64_t lo, int64_t hi, int64_t* out);
Status ReadUint(const Json& j, const char* key, uint64_t* out);
Status ReadString(const Json& j, const char* key, std::string* out);
Status ReadBool(const Json& j, const char* key, bool* out);
Status ReadFloat(const Json& j, const char* key, float* out);
Status ReadDouble(const Json& j, const char* key, double* out);
template <typename T>
Status ReadIntAs(const Json& j, const char* key, int64_t lo, int64_t hi, T* out) {
  int64_t v = static_cast<int64_t>(*out);
  DELTAMAP_RETURN_IF_ERROR(ReadInt(j, key, lo, hi, &v));
  *out = static_cast<T>(v);
  return Status::Ok();
}

// Parses a JSON object body; kInvalidArgument when it is not one, nests
// deeper than kMaxJsonDepth, or ... (both checked before the parser builds
// anything).
inline constexpr size_t kMaxJsonDepth = 64;
// ... or holds more values than a full session batch of 1,000 x 4,096 floats.
inline constexpr size_t kMaxJsonValues = size_t{1} << 22;
Result<Json> ParseObject(std::string_view body);

// Compact text of `j`. Strings from clients (names, messages that quote
// them) need not be valid UTF-8: invalid bytes become U+FFFD instead of an
// exception.
std::string Dump(const OJson& j);

}  // namespace deltamap::api::wire
