// Online subcommands of the `deltamap` CLI: they talk to a deltamapd over
// HTTP only (HttpClient) and never open a store. Progress lines go to
// `progress` only when it is a terminal; everything written to `out` is
// machine-readable (tab-separated lines or JSON).
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "deltamap/api/map_types.h"
#include "deltamap/base/status.h"
#include "deltamap/clients/http_client.h"
#include "deltamap/index/eval.h"

namespace deltamap::clients {

struct Terminal {
  bool progress = false;  // draw progress lines (stderr is a TTY)
};

// GET /v1/maps: one line per map (name, state, frames, traverses), or the raw JSON.
Status MapsList(HttpClient& c, bool json, std::ostream& out);
Status MapsStatus(HttpClient& c, const std::string& map, std::ostream& out);
// PUT /v1/maps/{map} with a JSON config body.
Status MapsCreate(HttpClient& c, const std::string& map, const api::MapConfig& config, std::ostream& out);
Status MapsDelete(HttpClient& c, const std::string& map, std::ostream& out);

struct UploadOptions {
  size_t chunk_frames = 1000;
  std::string positions;                 // optional N x 2 .npy, uploaded after the commit
  bool wait = true;                      // wait for the build to finish
  std::optional<api::MapConfig> create;  // create the map first with this config (dim taken from the file)
  // Called after each acknowledged chunk with the number sent so far (tests
  // use it to kill an upload at a known point).
  std::function<void(uint64_t chunks_sent)> after_chunk;
  double poll_s = 0.25;
  // In a replica group: once built, wait until at least this many followers
  // serve the new generation (the commit is then durable through a failover).
  uint32_t min_replicas = 0;
  // How long to ride through a writer going away (a restart, a failover):
  // lost connections, 502/503/504/429 and a group with no writer yet are
  // retried with backoff, and the upload resumes from what the (new)
  // writer holds; a commit its writer lost is sent again.
  double failover_s = 120;
  std::ostream* log = nullptr;  // one line per resumption; null = stderr
};
struct UploadResult {
  uint64_t frames = 0;
  uint64_t resumed_from = 0;  // frames already staged on the server when we started
  uint64_t chunks_sent = 0;
  double upload_s = 0, build_s = 0;
  std::string state;  // the map's state at the end
  uint64_t generation = 0;
  uint32_t replicas = 0;  // followers serving it at the end (with min_replicas)
  uint32_t resumptions = 0;  // times the upload went on after its writer went away
};
// Chunked upload of a traverse, resumable: frames the server already holds
// staged for this traverse (from an interrupted run) are not sent again.
// Then the commit, and (with wait) the build, with its phase and progress,
// and (with min_replicas) its replication. Rides through a failover
// (UploadOptions::failover_s).
Result<UploadResult> Upload(HttpClient& c, const std::string& map, const std::string& traverse, const std::string& npy,
                            const UploadOptions& opts, const Terminal& term);
// Polls GET /v1/maps/{map} until the map is ready or failed; returns the state.
Result<std::string> WaitForBuild(HttpClient& c, const std::string& map, const Terminal& term, double poll_s = 0.25,
                                 double timeout_s = 24 * 3600);

struct StreamOptions {
  size_t batch = 10;
  double fps = 0;                   // 0 = as fast as the server answers
  std::string session_json = "{}";  // options for the session open call
  std::string answers_path;         // save every answer, one JSON object per line
  std::string* answers = nullptr;   // the same lines, appended in memory
  bool print = true;                // one tab-separated line per frame on `out`
  int retries = 5;                  // per batch, on a lost connection, 429 or 503
  // A lost session (404, or 502/503/504 once retries are spent) is reopened
  // on the map and the batch resent there from seq 0 (docs/scaling.md,
  // "Client contract"); the answers keep the stream's numbering.
  bool reopen = true;
  std::ostream* log = nullptr;  // one line per reopen; null = stderr
};
struct StreamResult {
  std::string session_id;  // the last session's
  uint64_t frames = 0, matched = 0, retries = 0, reopens = 0;
  double seconds = 0;
};
// Replays a traverse through a session as a vehicle would.
Result<StreamResult> Stream(HttpClient& c, const std::string& map, const std::string& npy, const StreamOptions& opts,
                            std::ostream& out, const Terminal& term);

// Match records from saved answers: JSON lines of session answers
// ({"frames": [...]} per line, as `stream --answers` and clients/curl save
// them), or one batch-match answer. A frame's query index is its "centre";
// warming-up frames are skipped; a retried batch counts once. distance is
// the SeqMatch score (or the ratio, by_ratio); ranked from "ranked" if present.
Result<std::vector<index::MatchRecord>> ParseAnswers(const std::string& text, bool by_ratio);
// The same with distance = 1 - confidence (+inf for stationary frames,
// which are never accepted): for `deltamap calibrate`. kInvalidArgument
// when the answers carry no confidence.
Result<std::vector<index::MatchRecord>> ParseAnswersByConfidence(const std::string& text);
bool LooksLikeAnswers(const std::string& text);

}  // namespace deltamap::clients
