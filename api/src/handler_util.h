// What the REST handlers share: responses, query parameters, descriptor
// bodies in their three encodings, the ready snapshot of a map, metrics.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "deltamap/api/map_store.h"
#include "deltamap/api/rest.h"
#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"
#include "router.h"

namespace deltamap::api {

// A JSON response with an already encoded body (wire.h).
HttpResponse JsonResponse(int status, std::string body);
// The error response of `s` for this call.
HttpResponse Fail(const Call& c, const Status& s, int http_status = 0);

// A boolean query parameter: present and not "0" or "false".
bool QueryFlag(const HttpRequest& req, const std::string& name);
// A non-negative integer query parameter; `fallback` when absent and not required.
Result<uint64_t> QueryInt(const HttpRequest& req, const std::string& name, bool required, uint64_t fallback = 0);

// Descriptors from a body: .npy (sniffed by magic), raw little-endian values
// with an X-Shape: N,D header (X-Dtype: a NumPy descr, default <f4), or JSON
// {"<key>": [[...]]}. `dim` 0 takes any width; another width is
// kUnprocessable. *json_seq gets a JSON body's "seq" when present.
Result<index::Matrix> ParseDescriptors(const HttpRequest& req, uint32_t dim, const char* key = "descriptors",
                                       std::optional<uint64_t>* json_seq = nullptr);
// The same into *out, reusing its buffer when the size matches (.npy and
// raw bodies; a JSON body is decoded and moved in).
Status ParseDescriptorsInto(const HttpRequest& req, uint32_t dim, index::Matrix* out, const char* key = "descriptors",
                            std::optional<uint64_t>* json_seq = nullptr);

// The served generation of a map, or why there is none (unknown map: 404;
// not ready: 409 naming its state).
Result<std::shared_ptr<const MapSnapshot>> ReadySnapshot(const MapStore& store, const std::string& map);

// Reports one session batch or batch match to the observer, if any.
void ObserveFrames(const RestOptions& opts, MatchKind kind, const FrameOutcomes& frames, double seconds);

class BuildPool;
// Queues the build of a staged traverse's commit on `builds` (the caller
// has checked MapStore::CheckCommit); the builds queued ahead of it.
// Defined in routes_traverses.cc.
size_t SubmitCommit(BuildPool& builds, MapStore& store, const RestOptions& opts, const std::string& map,
                    const std::string& traverse);

}  // namespace deltamap::api
