#include "deltamap/clients/online.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <ostream>
#include <sstream>
#include <thread>

#include "deltamap/clients/offline.h"

namespace deltamap::clients {
namespace {

using json = nlohmann::json;

double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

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
  if (s < 60) std::snprintf(b, sizeof(b), "%.0fs", s);
  else if (s < 3600) std::snprintf(b, sizeof(b), "%dm%02ds", static_cast<int>(s) / 60, static_cast<int>(s) % 60);
  else std::snprintf(b, sizeof(b), "%dh%02dm", static_cast<int>(s) / 3600, static_cast<int>(s) % 3600 / 60);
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

Result<json> GetJson(HttpClient& c, const std::string& target) {
  auto r = c.Request("GET", target);
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(r));
  json j = json::parse(r->body, nullptr, false);
  if (j.is_discarded()) return Status::Internal("the server sent malformed JSON for " + target);
  return j;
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

}  // namespace

Status MapsList(HttpClient& c, bool as_json, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(json j, GetJson(c, "/v1/maps"));
  if (as_json) {
    out << j.dump(2) << "\n";
    return Status::Ok();
  }
  for (const auto& m : j["maps"]) {
    out << m.value("name", "") << "\t" << m.value("state", "") << "\t" << m.value("frames", 0) << " frames\t"
        << m["traverses"].size() << " traverses\t" << m.value("index", "") << "\n";
  }
  return Status::Ok();
}

Status MapsStatus(HttpClient& c, const std::string& map, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(json j, GetJson(c, "/v1/maps/" + Esc(map)));
  out << j.dump(2) << "\n";
  return Status::Ok();
}

Status MapsCreate(HttpClient& c, const std::string& map, const std::string& config_json, std::ostream& out) {
  auto r = c.Request("PUT", "/v1/maps/" + Esc(map), config_json, "application/json");
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(r));
  out << (r->status == 201 ? "created" : "exists with the same configuration:") << " map " << map << "\n";
  return Status::Ok();
}

Status MapsDelete(HttpClient& c, const std::string& map, std::ostream& out) {
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(c.Request("DELETE", "/v1/maps/" + Esc(map))));
  out << "deleted map " << map << "\n";
  return Status::Ok();
}

Result<std::string> WaitForBuild(HttpClient& c, const std::string& map, const Terminal& term, double poll_s,
                                 double timeout_s) {
  const double t0 = Now();
  bool saw_build = false;
  while (true) {
    DELTAMAP_ASSIGN_OR_RETURN(json s, GetJson(c, "/v1/maps/" + Esc(map)));
    const std::string state = s.value("state", "");
    if (state == "building") saw_build = true;
    if (state == "ready" || state == "failed" || (state == "empty" && Now() - t0 > 5)) {
      if (saw_build) {
        Progress(term, "build " + map + " " + Bar(1.0) + " 100%  " + state + " in " + Duration(Now() - t0));
        ProgressEnd(term);
      }
      if (state == "failed") return Status::Internal("map '" + map + "' failed to build: " + s.value("message", ""));
      return state;
    }
    if (state == "building") {
      const double p = s.value("progress", 0.0);
      Progress(term, "build " + map + " " + Bar(p) + " " + std::to_string(static_cast<int>(p * 100)) + "%  phase " +
                         s.value("phase", "") + "  " + Duration(Now() - t0));
    }
    if (Now() - t0 > timeout_s) return Status::Unavailable("map '" + map + "' still " + state);
    std::this_thread::sleep_for(std::chrono::duration<double>(poll_s));
  }
}

Result<UploadResult> Upload(HttpClient& c, const std::string& map, const std::string& traverse, const std::string& npy,
                            const UploadOptions& opts, const Terminal& term) {
  if (opts.chunk_frames == 0) return Status::InvalidArgument("--chunk-frames must be positive");
  DELTAMAP_ASSIGN_OR_RETURN(auto reader, NpyRowReader::Open(npy));
  const std::string base = "/v1/maps/" + Esc(map);
  if (!opts.create_config.empty()) {
    json cfg = json::parse(opts.create_config, nullptr, false);
    if (cfg.is_discarded() || !cfg.is_object()) return Status::InvalidArgument("map config must be a JSON object");
    cfg["dim"] = reader->dim();
    DELTAMAP_RETURN_IF_ERROR(Expect2xx(c.Request("PUT", base, cfg.dump(), "application/json")));
  }
  auto status = GetJson(c, base);
  if (status.status().code() == StatusCode::kNotFound) {
    return Status::NotFound("map '" + map + "' does not exist: create it first (deltamap maps create " + map +
                            " --dim " + std::to_string(reader->dim()) + ", or upload --create)");
  }
  if (!status.ok()) return status.status();
  const json& st = *status;
  if (st["config"].value("dim", 0u) != reader->dim()) {
    return Status::InvalidArgument("map '" + map + "' takes " + std::to_string(st["config"].value("dim", 0u)) +
                                   "-D descriptors, " + npy + " has " + std::to_string(reader->dim()));
  }
  for (const auto& t : st["traverses"]) {
    if (t.value("name", "") == traverse) {
      return Status::AlreadyExists("traverse '" + traverse + "' is already committed to map '" + map +
                                   "' (delete it first: DELETE " + base + "/traverses/" + traverse + ")");
    }
  }
  UploadResult res;
  res.frames = reader->rows();
  for (const auto& s : st["staging"]) {
    if (s.value("traverse", "") == traverse) res.resumed_from = std::min<uint64_t>(s.value("contiguous_frames", 0ull), res.frames);
  }
  if (res.resumed_from > 0) {
    std::fprintf(stderr, "deltamap: resuming upload of %s/%s at frame %llu of %llu (already on the server)\n", map.c_str(),
                 traverse.c_str(), static_cast<unsigned long long>(res.resumed_from),
                 static_cast<unsigned long long>(res.frames));
  }
  DELTAMAP_RETURN_IF_ERROR(reader->Seek(res.resumed_from));
  const char* kill_after = std::getenv("DELTAMAP_TEST_KILL_AFTER_CHUNKS");  // tests: a real kill at a known point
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
    if (kill_after && res.chunks_sent == std::strtoull(kill_after, nullptr, 10)) {
      std::fflush(stderr);
      std::raise(SIGKILL);
    }
  }
  ProgressEnd(term);
  res.upload_s = Now() - t0;
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(c.Request("POST", base + "/traverses/" + Esc(traverse) + "/commit", "")));
  const double tb = Now();
  res.state = "building";
  if (opts.wait) {
    DELTAMAP_ASSIGN_OR_RETURN(res.state, WaitForBuild(c, map, term, opts.poll_s));
    res.build_s = Now() - tb;
  }
  if (!opts.positions.empty()) {
    DELTAMAP_ASSIGN_OR_RETURN(std::string pos, ReadFile(opts.positions));
    DELTAMAP_RETURN_IF_ERROR(Expect2xx(c.Request("PUT", base + "/traverses/" + Esc(traverse) + "/positions", pos,
                                                 "application/x-npy")));
  }
  return res;
}

Result<StreamResult> Stream(HttpClient& c, const std::string& map, const std::string& npy, const StreamOptions& opts,
                            std::ostream& out, const Terminal& term) {
  if (opts.batch == 0) return Status::InvalidArgument("--batch must be positive");
  DELTAMAP_ASSIGN_OR_RETURN(auto reader, NpyRowReader::Open(npy));
  auto open = c.Request("POST", "/v1/maps/" + Esc(map) + "/sessions", opts.session_json, "application/json");
  DELTAMAP_RETURN_IF_ERROR(Expect2xx(open));
  json o = json::parse(open->body, nullptr, false);
  StreamResult res;
  res.session_id = o.value("session_id", "");
  if (res.session_id.empty()) return Status::Internal("the server did not return a session id");
  std::ofstream answers;
  if (!opts.answers_path.empty()) {
    answers.open(opts.answers_path, std::ios::trunc);
    if (!answers) return Status::InvalidArgument("cannot write '" + opts.answers_path + "'");
  }
  const double t0 = Now();
  std::string raw;
  HttpClient::Headers h;
  for (uint64_t seq = 0; seq < reader->rows();) {
    const size_t n = static_cast<size_t>(std::min<uint64_t>(opts.batch, reader->rows() - seq));
    if (opts.fps > 0) {  // the camera: frame seq is due at seq / fps
      const double wait = t0 + static_cast<double>(seq + n - 1) / opts.fps - Now();
      if (wait > 0) std::this_thread::sleep_for(std::chrono::duration<double>(wait));
    }
    DELTAMAP_RETURN_IF_ERROR(NextRawBody(*reader, n, &raw, &h));
    const std::string target = "/v1/sessions/" + res.session_id + "/frames?seq=" + std::to_string(seq);
    // Retrying the same seq is safe: the server answers a repeated batch
    // from its record without applying it twice.
    const Result<HttpReply> r = PostIdempotent(c, target, raw, h, opts.retries, 100, &res.retries);
    DELTAMAP_RETURN_IF_ERROR(Expect2xx(r));
    json a = json::parse(r->body, nullptr, false);
    if (a.is_discarded() || !a.contains("frames")) return Status::Internal("malformed answer for " + target);
    if (answers.is_open()) answers << r->body << "\n";
    if (opts.answers) opts.answers->append(r->body).push_back('\n');
    for (const auto& f : a["frames"]) {
      const bool has = f["match"].is_object();
      res.matched += f.value("status", "") == "matched";
      if (opts.print) {
        out << f.value("seq", 0) << "\t" << f.value("status", "") << "\t" << f.value("centre", -1);
        if (has) {
          out << "\t" << f["match"].value("traverse", "") << "\t" << f["match"].value("frame", -1) << "\t"
              << f["match"].value("score", 0.0) << "\t" << f["match"].value("ratio", 1.0) << "\t"
              << f.value("current_frame_estimate", -1);
        }
        out << "\n";
      }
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
  (void)c.Request("DELETE", "/v1/sessions/" + res.session_id);
  return res;
}

bool LooksLikeAnswers(const std::string& text) {
  for (char ch : text) {
    if (ch == ' ' || ch == '\n' || ch == '\r' || ch == '\t') continue;
    return ch == '{';
  }
  return false;
}

Result<std::vector<index::MatchRecord>> ParseAnswers(const std::string& text, bool by_ratio) {
  std::map<int64_t, index::MatchRecord> by_query;  // a retried batch appears twice: the last wins
  auto take = [&](const json& a, size_t line) -> Status {
    if (!a.is_object() || !a.contains("frames") || !a["frames"].is_array()) {
      return Status::InvalidArgument("answer " + std::to_string(line) + " has no 'frames' array");
    }
    for (const auto& f : a["frames"]) {
      const int64_t centre = f.contains("centre") && f["centre"].is_number_integer() ? f["centre"].get<int64_t>() : -1;
      if (centre < 0) continue;
      index::MatchRecord r;
      r.query = centre;
      if (f.contains("match") && f["match"].is_object()) {
        const json& m = f["match"];
        r.ref = m.value("frame", int64_t{-1});
        r.distance = by_ratio ? m.value("ratio", 1.0) : m.value("score", 0.0);
      }
      if (f.contains("ranked") && f["ranked"].is_array()) {
        for (const auto& x : f["ranked"]) r.ranked.push_back(x.get<int64_t>());
      }
      by_query[centre] = std::move(r);
    }
    return Status::Ok();
  };
  json whole = json::parse(text, nullptr, false);
  if (!whole.is_discarded()) {
    DELTAMAP_RETURN_IF_ERROR(take(whole, 1));
  } else {
    std::istringstream in(text);
    std::string line;
    size_t n = 0;
    while (std::getline(in, line)) {
      ++n;
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      json a = json::parse(line, nullptr, false);
      if (a.is_discarded()) return Status::InvalidArgument("answer line " + std::to_string(n) + " is not JSON");
      DELTAMAP_RETURN_IF_ERROR(take(a, n));
    }
  }
  if (by_query.empty()) return Status::InvalidArgument("no matched frames in the answers");
  std::vector<index::MatchRecord> out;
  out.reserve(by_query.size());
  for (auto& [q, r] : by_query) out.push_back(std::move(r));
  return out;
}

}  // namespace deltamap::clients
