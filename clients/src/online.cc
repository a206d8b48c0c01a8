#include "deltamap/clients/online.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <ostream>
#include <sstream>
#include <thread>

#include "deltamap/api/wire.h"
#include "deltamap/clients/offline.h"

namespace deltamap::clients {
namespace {

namespace wire = api::wire;
using api::FrameAnswer;
using api::FrameStatus;
using api::FrameStatusName;

double Now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

std::string Esc(const std::string& s) {  // path segment
  std::string out;
  for (unsigned char ch : s) {
    if (std::isalnum(ch) || ch == '-' || ch == '_' || ch == '.' || ch == '~') {
      out += static_cast<char>(ch);
    } else {
      char b[4];
      std::snprintf(b, sizeof(b), "%%%02X", ch);
      out += b;
    }
  }
  return out;
}

void Progress(const Terminal& t, const std::string& line) {
  if (t.progress) std::fprintf(stderr, "\r\033[K%s", line.c_str());
}
void ProgressEnd(const Terminal& t) {
  if (t.progress) std::fputc('\n', stderr);
}

std::string Duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  char b[32];
  if (s < 60)
    std::snprintf(b, sizeof(b), "%.0fs", s);
  else if (s < 3600)
    std::snprintf(b, sizeof(b), "%dm%02ds", static_cast<int>(s) / 60, static_cast<int>(s) % 60);
  else
    std::snprintf(b, sizeof(b), "%dh%02dm", static_cast<int>(s) / 3600, static_cast<int>(s) % 3600 / 60);
  return b;
}

std::string Bar(double frac, int width = 24) {
  frac = std::clamp(frac, 0.0, 1.0);
  const int full = static_cast<int>(frac * width);
  std::string b(static_cast<size_t>(width) + 2, '.');
  b.front() = '[';
  b.back() = ']';
  for (int i = 0; i < full; ++i) b[static_cast<size_t>(i) + 1] = '#';
  return b;
}

Status Expect2xx(const Result<HttpReply>& r) { return r.ok() ? ReplyStatus(*r) : r.status(); }

// A request whose repetition is harmless (a read, a create with the same
// config, a delete), sent again through a writer's restart or a failover:
// a lost connection (once some server has answered: before that it is a
// wrong URL, said at once), 502/503/504, 429 or a group with no writer
// elected yet is retried with backoff for up to `patience_s` seconds.
Result<HttpReply> RequestRiding(HttpClient& c, const std::string& method, const std::string& target,
                                const std::string& body = "", const std::string& content_type = "",
                                double patience_s = 30) {
  const double deadline = Now() + patience_s;
  for (int attempt = 0;; ++attempt) {
    auto r = c.Request(method, target, body, content_type);
    const bool again = (!r.ok() && c.answered_once()) || (r.ok() && r->status == 429) || r->status == 502 || r->status == 503 || r->status == 504 ||
                       (r->status == 409 && ReplyError(*r).find("no writer is elected") != std::string::npos);
    if (!again || Now() > deadline) return r;
    std::this_thread::sleep_for(std::chrono::milliseconds(std::min(2000, 100 << std::min(attempt, 5))));
  }
}

Result<api::MapStatus> GetMapStatus(HttpClient& c, const std::string& map) {
  const std::string target = "/v1/maps/" + Esc(map);
  auto r = RequestRiding(c, "GET", target);
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(r));
  auto s = wire::DecodeMapStatus(r->body);
  if (!s.ok())
    return Status::Internal("the server sent a malformed answer for " + target + ": " + s.status().message());
  return s;
}

// The next n rows of a .npy as one raw body, with the headers that carry its
// shape and dtype.
Status NextRawBody(NpyRowReader& reader, size_t n, std::string* body, HttpClient::Headers* headers) {
  DELTAMAP_RETURN_IF_ERROR(reader.NextRaw(n, body));
  *headers = {{"X-Shape", std::to_string(n) + "," + std::to_string(reader.dim())}, {"X-Dtype", reader.header().descr}};
  return Status::Ok();
}

// POST of a request the server applies at most once (a chunk at its offset,
// a batch at its seq): resent on a lost connection, 429 or 503, up to
// `retries` more times with exponential backoff from base_ms. *failed counts
// the attempts that failed.
Result<HttpReply> PostIdempotent(HttpClient& c, const std::string& target, const std::string& body,
                                 const HttpClient::Headers& headers, int retries, int base_ms, uint64_t* failed) {
  Result<HttpReply> r = Status::Unavailable("not sent");
  for (int attempt = 0; attempt <= retries; ++attempt) {
    r = c.Request("POST", target, body, "application/octet-stream", headers);
    if (r.ok() && r->status != 503 && r->status != 429) return r;
    if (failed) ++*failed;
    if (attempt < retries) std::this_thread::sleep_for(std::chrono::milliseconds(base_ms << std::min(attempt, 5)));
  }
  return r;
}

// One tab-separated line: seq, status, centre[, traverse, frame, score, ratio,
// current frame]; a revision (the filter's smoothed answer for an earlier
// centre, which replaces that centre's line) ends with a "revised" field.
void PrintFrame(const FrameAnswer& f, std::ostream& out) {
  out << f.seq << "\t" << FrameStatusName(f.status) << "\t" << f.centre;
  if (f.has_match) {
    out << "\t" << f.traverse_name << "\t" << f.frame << "\t" << f.score << "\t" << f.ratio << "\t"
        << f.current_frame_estimate;
  }
  if (f.revised) out << "\trevised";
  out << "\n";
}

}  // namespace

Status MapsList(HttpClient& c, bool as_json, std::ostream& out) {
  auto r = RequestRiding(c, "GET", "/v1/maps");
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(r));
  if (as_json) {
    out << wire::PrettyJson(r->body) << "\n";
    return Status::Ok();
  }
  auto maps = wire::DecodeMapList(r->body);
  if (!maps.ok()) return Status::Internal("the server sent a malformed map list: " + maps.status().message());
  for (const auto& m : *maps) {
    out << m.name << "\t" << api::MapStateName(m.state) << "\t" << m.frames << " frames\t" << m.traverses.size()
        << " traverses\t" << m.index_description << "\n";
  }
  return Status::Ok();
}

Status MapsStatus(HttpClient& c, const std::string& map, std::ostream& out) {
  auto r = RequestRiding(c, "GET", "/v1/maps/" + Esc(map));
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(r));
  out << wire::PrettyJson(r->body) << "\n";
  return Status::Ok();
}

Status MapsCreate(HttpClient& c, const std::string& map, const api::MapConfig& config, std::ostream& out) {
  auto r = RequestRiding(c, "PUT", "/v1/maps/" + Esc(map), wire::EncodeMapConfig(config), "application/json");
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(r));
  out << (r->status == 201 ? "created" : "exists with the same configuration:") << " map " << map << "\n";
  return Status::Ok();
}

Status MapsDelete(HttpClient& c, const std::string& map, std::ostream& out) {
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(RequestRiding(c, "DELETE", "/v1/maps/" + Esc(map))));
  out << "deleted map " << map << "\n";
  return Status::Ok();
}

Result<std::string> WaitForBuild(HttpClient& c, const std::string& map, const Terminal& term, double poll_s,
                                 double timeout_s) {
  const double t0 = Now();
  bool saw_build = false;
  while (true) {
    DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus s, GetMapStatus(c, map));
    const std::string state = api::MapStateName(s.state);
    if (state == "building") saw_build = true;
    if (state == "ready" || state == "failed" || (state == "empty" && Now() - t0 > 5)) {
      if (saw_build) {
        Progress(term, "build " + map + " " + Bar(1.0) + " 100%  " + state + " in " + Duration(Now() - t0));
        ProgressEnd(term);
      }
      if (state == "failed") return Status::Internal("map '" + map + "' failed to build: " + s.message);
      return state;
    }
    if (state == "building") {
      const double p = s.progress;
      Progress(term, "build " + map + " " + Bar(p) + " " + std::to_string(static_cast<int>(p * 100)) + "%  phase " +
                         s.phase + "  " + Duration(Now() - t0));
    }
    if (Now() - t0 > timeout_s) return Status::Unavailable("map '" + map + "' still " + state);
    std::this_thread::sleep_for(std::chrono::duration<double>(poll_s));
  }
}

namespace {

// What a failover looks like from a client: the connection is lost, a proxy
// answers 502/503/504, the server 429, or a group member says it has no
// writer yet (a 409 naming a writer was already followed by HttpClient).
bool Transient(const Status& s, const HttpClient& c) {
  return (s.code() == StatusCode::kUnavailable && (c.answered_once() || s.message().rfind("cannot connect", 0) != 0)) || s.message().rfind("HTTP 429", 0) == 0 ||
         (s.code() == StatusCode::kFailedPrecondition && s.message().find("replica group") != std::string::npos);
}

bool HasTraverse(const api::MapStatus& s, const std::string& traverse) {
  return std::any_of(s.traverses.begin(), s.traverses.end(), [&](const auto& t) { return t.name == traverse; });
}

// Polls the map until `min` followers serve its generation.
Status WaitForReplicas(HttpClient& c, const std::string& map, const std::string& traverse, uint32_t min,
                       double poll_s, double deadline, UploadResult* res) {
  while (true) {
    DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus s, GetMapStatus(c, map));
    if (!s.replicas) {
      return Status::InvalidArgument("--min-replicas needs a replica group, and " + c.current_url() +
                                     " reports no replicas (start deltamapd with --group)");
    }
    if (!HasTraverse(s, traverse)) return Status::Unavailable("the writer lost the commit of '" + traverse + "'");
    res->replicas = *s.replicas;
    res->generation = s.generation;
    if (*s.replicas >= min) return Status::Ok();
    if (Now() > deadline) {
      return Status::Unavailable("map '" + map + "' generation " + std::to_string(s.generation) + " has " +
                                 std::to_string(*s.replicas) + " replicas, not " + std::to_string(min));
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(poll_s));
  }
}


Result<UploadResult> AfterCommit(HttpClient& c, const std::string& map, const std::string& traverse,
                                 const UploadOptions& opts, const Terminal& term, double deadline, UploadResult res);

// One pass of Upload: from what the server holds now to the end.
Result<UploadResult> UploadOnce(HttpClient& c, const std::string& map, const std::string& traverse,
                                const std::string& npy, const UploadOptions& opts, const Terminal& term,
                                double deadline, bool* committed) {
  if (opts.chunk_frames == 0) return Status::InvalidArgument("--chunk-frames must be positive");
  DELTAMAP_ASSIGN_OR_RETURN(auto reader, NpyRowReader::Open(npy));
  const std::string base = "/v1/maps/" + Esc(map);
  if (opts.create) {
    api::MapConfig cfg = *opts.create;
    cfg.dim = static_cast<uint32_t>(reader->dim());
    DELTAMAP_RETURN_IF_ERROR(Expect2xx(c.Request("PUT", base, wire::EncodeMapConfig(cfg), "application/json")));
  }
  auto status = GetMapStatus(c, map);
  if (status.status().code() == StatusCode::kNotFound) {
    return Status::NotFound("map '" + map + "' does not exist: create it first (deltamap maps create " + map +
                            " --dim " + std::to_string(reader->dim()) + ", or upload --create)");
  }
  if (!status.ok()) return status.status();
  const api::MapStatus& st = *status;
  if (st.config.dim != reader->dim()) {
    return Status::InvalidArgument("map '" + map + "' takes " + std::to_string(st.config.dim) + "-D descriptors, " +
                                   npy + " has " + std::to_string(reader->dim()));
  }
  UploadResult res;
  if (HasTraverse(st, traverse)) {
    if (*committed) return AfterCommit(c, map, traverse, opts, term, deadline, res);  // ours, acknowledged earlier
    return Status::AlreadyExists("traverse '" + traverse + "' is already committed to map '" + map +
                                 "' (delete it first: DELETE " + base + "/traverses/" + traverse + ")");
  }
  res.frames = reader->rows();
  for (const auto& [name, contiguous] : st.staging) {
    if (name == traverse) res.resumed_from = std::min<uint64_t>(contiguous, res.frames);
  }
  if (res.resumed_from > 0) {
    std::fprintf(stderr, "deltamap: resuming upload of %s/%s at frame %llu of %llu (already on the server)\n",
                 map.c_str(), traverse.c_str(), static_cast<unsigned long long>(res.resumed_from),
                 static_cast<unsigned long long>(res.frames));
  }
  DELTAMAP_RETURN_IF_ERROR(reader->Seek(res.resumed_from));
  const double t0 = Now();
  std::string raw;
  HttpClient::Headers h;
  for (uint64_t off = res.resumed_from; off < res.frames;) {
    const size_t n = static_cast<size_t>(std::min<uint64_t>(opts.chunk_frames, res.frames - off));
    DELTAMAP_RETURN_IF_ERROR(NextRawBody(*reader, n, &raw, &h));
    const std::string target = base + "/traverses/" + Esc(traverse) + "/chunks?offset=" + std::to_string(off);
    // A chunk already stored at its offset is acknowledged, so resending is safe.
    DELTAMAP_RETURN_IF_ERROR(Expect2xx(PostIdempotent(c, target, raw, h, 4, 200, nullptr)));
    ++res.chunks_sent;
    off += n;
    const double el = Now() - t0, rate = static_cast<double>(off - res.resumed_from) / std::max(el, 1e-9);
    Progress(term, "upload " + map + "/" + traverse + " " + Bar(static_cast<double>(off) / res.frames) + " " +
                       std::to_string(off) + "/" + std::to_string(res.frames) + " frames  " +
                       std::to_string(static_cast<int>(rate)) + " frames/s  ETA " +
                       Duration(static_cast<double>(res.frames - off) / rate));
    if (opts.after_chunk) opts.after_chunk(res.chunks_sent);
  }
  ProgressEnd(term);
  res.upload_s = Now() - t0;
  const Status commit = Expect2xx(c.Request("POST", base + "/traverses/" + Esc(traverse) + "/commit", ""));
  // A commit sent again while the first one builds is refused as building: it is ours.
  if (!commit.ok() && !(*committed && commit.message().find("building") != std::string::npos)) return commit;
  *committed = true;
  return AfterCommit(c, map, traverse, opts, term, deadline, res);
}

Result<UploadResult> AfterCommit(HttpClient& c, const std::string& map, const std::string& traverse,
                                 const UploadOptions& opts, const Terminal& term, double deadline, UploadResult res) {
  const std::string base = "/v1/maps/" + Esc(map);
  const double tb = Now();
  res.state = "building";
  if (opts.wait || opts.min_replicas > 0) {
    DELTAMAP_ASSIGN_OR_RETURN(res.state, WaitForBuild(c, map, term, opts.poll_s));
    res.build_s = Now() - tb;
    DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus s, GetMapStatus(c, map));
    // A writer that died after acknowledging the commit, before any follower
    // served it: the new writer never had it, so it is sent again.
    if (!HasTraverse(s, traverse)) return Status::Unavailable("the writer lost the commit of '" + traverse + "'");
    res.generation = s.generation;
  }
  if (opts.min_replicas > 0) {
    DELTAMAP_RETURN_IF_ERROR(WaitForReplicas(c, map, traverse, opts.min_replicas, opts.poll_s, deadline, &res));
  }
  if (!opts.positions.empty()) {
    DELTAMAP_ASSIGN_OR_RETURN(std::string pos, ReadFile(opts.positions));
    DELTAMAP_RETURN_IF_ERROR(
        Expect2xx(c.Request("PUT", base + "/traverses/" + Esc(traverse) + "/positions", pos, "application/x-npy")));
  }
  return res;
}

}  // namespace

Result<UploadResult> Upload(HttpClient& c, const std::string& map, const std::string& traverse, const std::string& npy,
                            const UploadOptions& opts, const Terminal& term) {
  const double deadline = Now() + opts.failover_s;
  bool committed = false;
  uint32_t resumptions = 0;
  for (int attempt = 0;; ++attempt) {
    auto r = UploadOnce(c, map, traverse, npy, opts, term, deadline, &committed);
    if (r.ok()) r->resumptions = resumptions;
    // A map this upload creates may be missing on a new writer (its creation
    // was not replicated yet): the next pass creates it again.
    const bool recreate = opts.create && r.status().code() == StatusCode::kNotFound;
    if (r.ok() || !(Transient(r.status(), c) || recreate) || Now() > deadline) return r;
    ++resumptions;
    (opts.log ? *opts.log : std::cerr) << "deltamap: " << r.status().message() << "; resuming the upload of " << map
                                       << "/" << traverse << "\n";
    std::this_thread::sleep_for(std::chrono::milliseconds(std::min(4000, 250 << std::min(attempt, 4))));
  }
}

namespace {

Result<std::string> OpenSession(HttpClient& c, const std::string& map, const std::string& session_json) {
  auto open = c.Request("POST", "/v1/maps/" + Esc(map) + "/sessions", session_json, "application/json");
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(open));
  auto opened = wire::DecodeSessionOpened(open->body);
  if (!opened.ok()) return Status::Internal("the server did not return a session id: " + opened.status().message());
  return opened->id;
}

// The session is gone (its node restarted, or it expired) or its node cannot
// be reached behind a proxy: reopen (docs/scaling.md, "Client contract").
bool SessionLost(const Result<HttpReply>& r) {
  return r.ok() && (r->status == 404 || r->status == 410 || r->status == 502 || r->status == 503 || r->status == 504);
}

// A vehicle's session as the stream sees it: the server's session and the
// stream's frame at which that session's seq 0 is.
struct LiveSession {
  std::string id;
  uint64_t base = 0;
};

// Posts frames [seq, seq + n) of the stream; reopens a lost session (then
// the batch is the new session's seq 0). Answers come back in the stream's
// numbering, and *body is their JSON in it.
Result<std::vector<FrameAnswer>> PostBatch(HttpClient& c, const std::string& map, const StreamOptions& opts,
                                                 uint64_t seq, const std::string& raw, const HttpClient::Headers& h,
                                                 LiveSession* s, StreamResult* res, std::string* body) {
  auto target = [&] { return "/v1/sessions/" + s->id + "/frames?seq=" + std::to_string(seq - s->base); };
  // Retrying the same seq is safe: the server answers a repeated batch from
  // its record without applying it twice.
  Result<HttpReply> r = PostIdempotent(c, target(), raw, h, opts.retries, 100, &res->retries);
  if (opts.reopen && SessionLost(r)) {
    const std::string old = s->id;
    const int status = r->status;
    DELTAMAP_ASSIGN_OR_RETURN(s->id, OpenSession(c, map, opts.session_json));
    s->base = seq;
    ++res->reopens;
    (opts.log ? *opts.log : std::cerr) << "deltamap: session " << old << " answered " << status << "; reopened as "
                                       << s->id << " on map " << map << ", resending from frame " << seq << "\n";
    r = PostIdempotent(c, target(), raw, h, opts.retries, 100, &res->retries);
  }
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(r));
  auto frames = wire::DecodeFrames(r->body);
  if (!frames.ok()) return Status::Internal("malformed answer for " + target() + ": " + frames.status().message());
  if (s->base == 0) {
    *body = std::move(r->body);
    return frames;
  }
  for (auto& f : *frames) {
    f.seq += s->base;
    if (f.centre >= 0) f.centre += static_cast<int64_t>(s->base);
  }
  *body = wire::EncodeFrames(*frames);
  return frames;
}

}  // namespace

Result<StreamResult> Stream(HttpClient& c, const std::string& map, const std::string& npy, const StreamOptions& opts,
                            std::ostream& out, const Terminal& term) {
  if (opts.batch == 0) return Status::InvalidArgument("--batch must be positive");
  DELTAMAP_ASSIGN_OR_RETURN(auto reader, NpyRowReader::Open(npy));
  LiveSession session;
  DELTAMAP_ASSIGN_OR_RETURN(session.id, OpenSession(c, map, opts.session_json));
  StreamResult res;
  std::ofstream answers;
  if (!opts.answers_path.empty()) {
    answers.open(opts.answers_path, std::ios::trunc);
    if (!answers) return Status::InvalidArgument("cannot write '" + opts.answers_path + "'");
  }
  const double t0 = Now();
  std::string raw, body;
  HttpClient::Headers h;
  for (uint64_t seq = 0; seq < reader->rows();) {
    const size_t n = static_cast<size_t>(std::min<uint64_t>(opts.batch, reader->rows() - seq));
    if (opts.fps > 0) {  // the camera: frame seq is due at seq / fps
      const double wait = t0 + static_cast<double>(seq + n - 1) / opts.fps - Now();
      if (wait > 0) std::this_thread::sleep_for(std::chrono::duration<double>(wait));
    }
    DELTAMAP_RETURN_IF_ERROR(NextRawBody(*reader, n, &raw, &h));
    DELTAMAP_ASSIGN_OR_RETURN(auto frames, PostBatch(c, map, opts, seq, raw, h, &session, &res, &body));
    if (answers.is_open()) answers << body << "\n";
    if (opts.answers) opts.answers->append(body).push_back('\n');
    for (const auto& f : frames) {
      res.matched += f.status == FrameStatus::kMatched && !f.revised;  // a revision re-answers an earlier frame
      if (opts.print) PrintFrame(f, out);
    }
    if (opts.print) out.flush();
    seq += n;
    res.frames = seq;
    const double el = Now() - t0;
    Progress(term, "stream " + map + " " + Bar(static_cast<double>(seq) / reader->rows()) + " " + std::to_string(seq) +
                       "/" + std::to_string(reader->rows()) + " frames  " +
                       std::to_string(static_cast<int>(static_cast<double>(seq) / std::max(el, 1e-9))) + " frames/s  " +
                       std::to_string(res.matched) + " matched");
  }
  ProgressEnd(term);
  res.seconds = Now() - t0;
  res.session_id = session.id;
  (void)c.Request("DELETE", "/v1/sessions/" + session.id);
  return res;
}

bool LooksLikeAnswers(const std::string& text) {
  for (char ch : text) {
    if (ch == ' ' || ch == '\n' || ch == '\r' || ch == '\t') continue;
    return ch == '{';
  }
  return false;
}

namespace {

// Adds one answer's frames to by_query (warming-up frames skipped; a later
// answer for the same centre replaces an earlier one).
enum class Score { kSeqMatch, kRatio, kConfidence };

Status TakeAnswer(std::string_view body, size_t line, Score score, std::map<int64_t, index::MatchRecord>* by_query) {
  auto frames = wire::DecodeFrames(body);
  if (!frames.ok()) return Status::InvalidArgument("answer " + std::to_string(line) + ": " + frames.status().message());
  for (const auto& f : *frames) {
    if (f.centre < 0) continue;
    index::MatchRecord r;
    r.query = f.centre;
    if (f.has_match) {
      r.ref = f.frame;
      r.distance = score == Score::kRatio ? f.ratio : f.score;
      if (score == Score::kConfidence) {
        if (!f.method) {
          return Status::InvalidArgument("answer " + std::to_string(line) +
                                         ": frames carry no confidence (answers of a server before 0.3?)");
        }
        // A stationary frame is never accepted, whatever its confidence.
        r.distance = f.status == FrameStatus::kStationary ? std::numeric_limits<double>::infinity() : 1.0 - f.confidence;
      }
    }
    if (f.ranked) r.ranked = *f.ranked;
    if (f.method) r.accepted = f.accepted;
    (*by_query)[f.centre] = std::move(r);
  }
  return Status::Ok();
}

}  // namespace

namespace {

Result<std::vector<index::MatchRecord>> ParseAnswersAs(const std::string& text, Score score) {
  std::map<int64_t, index::MatchRecord> by_query;  // a retried batch appears twice: the last wins
  if (wire::DecodeFrames(text).ok()) {
    DELTAMAP_RETURN_IF_ERROR(TakeAnswer(text, 1, score, &by_query));
  } else {
    std::istringstream in(text);
    std::string line;
    size_t n = 0;
    while (std::getline(in, line)) {
      ++n;
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      DELTAMAP_RETURN_IF_ERROR(TakeAnswer(line, n, score, &by_query));
    }
  }
  if (by_query.empty()) return Status::InvalidArgument("no matched frames in the answers");
  std::vector<index::MatchRecord> out;
  out.reserve(by_query.size());
  for (auto& [q, r] : by_query) out.push_back(std::move(r));
  return out;
}

}  // namespace

Result<std::vector<index::MatchRecord>> ParseAnswers(const std::string& text, bool by_ratio) {
  return ParseAnswersAs(text, by_ratio ? Score::kRatio : Score::kSeqMatch);
}

Result<std::vector<index::MatchRecord>> ParseAnswersByConfidence(const std::string& text) {
  return ParseAnswersAs(text, Score::kConfidence);
}

}  // namespace deltamap::clients
