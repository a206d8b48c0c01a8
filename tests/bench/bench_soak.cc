// Soak benchmark for deltamapd (not run by ctest): for --minutes, --sessions
// vehicles open a session, post --batches batches of 5 frames a few times a
// second, close it and start again, while one map maker uploads a traverse
// to a scratch map in chunks, commits it, waits for it to be ready and
// deletes the map, over and over. The server's RSS and thread count are
// sampled every 10 s; the report compares the RSS at the end (and its peak
// after 5 minutes) with its value at 5 minutes, and lists every answer that
// was not a success by status. A 409 or 429 is the client's own fault only
// if the server said why; anything else counts as an error.
//
//   bench_soak --port 8080 --server-pid PID [--minutes 30] [--sessions 200]
//              [--dim 64] [--batches 20] [--period-ms 250]
//
// Loopback only: the target is 127.0.0.1.
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

#include "bench_common.h"
#include "deltamap/clients/http_client.h"
#include "deltamap/index/npy.h"

using namespace deltamap;

namespace {

struct Tally {
  std::mutex mu;
  std::map<std::string, uint64_t> bad;  // "status what" -> count
  std::atomic<uint64_t> sessions{0}, frames{0}, uploads{0}, deletes{0};
  void Bad(const std::string& what) {
    std::lock_guard<std::mutex> l(mu);
    ++bad[what];
  }
};

long StatusField(const std::string& pid, const char* field) {
  return static_cast<long>(bench::ProcStatusField(pid, field));
}

// One request; false (and a tally entry) unless the status is `want`.
bool Call(clients::HttpClient& c, Tally& t, const char* what, const std::string& method, const std::string& target,
          const std::string& body, const std::string& type, int want, std::string* out = nullptr) {
  auto r = c.Request(method, target, body, type);
  if (!r.ok()) {
    t.Bad(std::string("transport ") + what + ": " + r.status().message());
    return false;
  }
  if (r->status != want) {
    t.Bad(std::to_string(r->status) + " " + what);
    return false;
  }
  if (out) *out = std::move(r->body);
  return true;
}

void Vehicle(const std::string& url, int id, const std::atomic<bool>& stop, const index::Matrix& route, int batches,
             int period_ms, Tally& t) {
  auto c = std::move(clients::HttpClient::Create(url, "")).value();
  size_t pos = static_cast<size_t>(id) * 37 % (route.rows() - 200);
  while (!stop) {
    std::string open;
    if (!Call(*c, t, "open", "POST", "/v1/maps/soak/sessions", "{}", "application/json", 201, &open)) {
      std::this_thread::sleep_for(std::chrono::seconds(1));
      continue;
    }
    const size_t a = open.find("\"session_id\":\"") + 14;
    const std::string sid = open.substr(a, open.find('"', a) - a);
    ++t.sessions;
    for (int b = 0; b < batches && !stop; ++b) {
      if (pos + 5 > route.rows()) pos = 0;
      const std::string body = index::EncodeNpy(route.view().Slice(pos, 5));
      pos += 5;
      const std::string target = "/v1/sessions/" + sid + "/frames?seq=" + std::to_string(5 * b);
      if (Call(*c, t, "frames", "POST", target, body, "application/x-npy", 200)) {
        t.frames += 5;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(period_ms));
    }
    Call(*c, t, "close", "DELETE", "/v1/sessions/" + sid, "", "", 200);
  }
}

void MapMaker(const std::string& url, const std::atomic<bool>& stop, const index::Matrix& traverse, Tally& t) {
  auto c = std::move(clients::HttpClient::Create(url, "")).value();
  const std::string cfg = R"({"dim": )" + std::to_string(traverse.dim()) + R"(, "pca_components": 16})";
  for (int round = 0; !stop; ++round) {
    const std::string map = "/v1/maps/churn" + std::to_string(round % 3);
    if (!Call(*c, t, "create", "PUT", map, cfg, "application/json", 201)) break;
    bool ok = true;
    for (size_t off = 0; ok && off < traverse.rows(); off += 500) {
      ok = Call(*c, t, "chunk", "POST", map + "/traverses/t/chunks?offset=" + std::to_string(off),
                index::EncodeNpy(traverse.view().Slice(off, 500)), "application/x-npy", 200);
    }
    if (ok && Call(*c, t, "commit", "POST", map + "/traverses/t/commit", "", "application/json", 202)) {
      std::string st;
      for (int i = 0; i < 600; ++i) {  // a delete while it builds would be 409
        if (!Call(*c, t, "status", "GET", map, "", "", 200, &st)) break;
        if (st.find("\"state\":\"ready\"") != std::string::npos) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      ++t.uploads;
    }
    if (Call(*c, t, "delete", "DELETE", map, "", "", 200)) ++t.deletes;
  }
}

}  // namespace

int main(int argc, char** argv) {
  const std::string url = "http://127.0.0.1:" + bench::Flag(argc, argv, "--port", "8080");
  const std::string pid = bench::Flag(argc, argv, "--server-pid", "");
  const double minutes = std::stod(bench::Flag(argc, argv, "--minutes", "30"));
  const int sessions = std::stoi(bench::Flag(argc, argv, "--sessions", "200"));
  const size_t dim = std::stoul(bench::Flag(argc, argv, "--dim", "64"));
  const int batches = std::stoi(bench::Flag(argc, argv, "--batches", "20"));
  const int period_ms = std::stoi(bench::Flag(argc, argv, "--period-ms", "250"));
  if (pid.empty()) {
    std::fprintf(stderr, "bench_soak: --server-pid is required (RSS and threads are the point)\n");
    return 2;
  }
  Tally t;
  index::Matrix reference, churn;
  bench::RouteGenerator(dim, 11).Next(&reference, 5000);
  bench::RouteGenerator(dim, 12).Next(&churn, 3000);
  const index::Matrix route = bench::QueryRoute(dim, 11, 5000, 0.5f, 0.3f);
  {
    auto c = std::move(clients::HttpClient::Create(url, "")).value();
    const std::string cfg = R"({"dim": )" + std::to_string(dim) + R"(, "pca_components": 16})";
    if (!Call(*c, t, "create", "PUT", "/v1/maps/soak", cfg, "application/json", 201) ||
        !Call(*c, t, "upload", "PUT", "/v1/maps/soak/traverses/ref", index::EncodeNpy(reference.view()),
              "application/x-npy", 202)) {
      std::fprintf(stderr, "bench_soak: setting up map 'soak' failed\n");
      return 1;
    }
    std::string st;
    while (st.find("\"state\":\"ready\"") == std::string::npos) {
      Call(*c, t, "status", "GET", "/v1/maps/soak", "", "", 200, &st);
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  std::atomic<bool> stop{false};
  std::vector<std::thread> threads;
  for (int i = 0; i < sessions; ++i)
    threads.emplace_back(Vehicle, url, i, std::cref(stop), std::cref(route), batches, period_ms, std::ref(t));
  threads.emplace_back(MapMaker, url, std::cref(stop), std::cref(churn), std::ref(t));
  const double t0 = bench::Now(), end = t0 + minutes * 60;
  double rss5 = 0, peak_after5 = 0, rss_end = 0;
  long thr_min = 1 << 30, thr_max = 0;
  std::printf("# minute rss_mb threads sessions frames uploads deletes\n");
  while (bench::Now() < end) {
    std::this_thread::sleep_for(std::chrono::seconds(10));
    const double m = (bench::Now() - t0) / 60, rss = StatusField(pid, "VmRSS:") / 1024.0;
    const long thr = StatusField(pid, "Threads:");
    if (rss <= 0 || thr < 0) {
      std::fprintf(stderr, "bench_soak: the server (pid %s) is gone\n", pid.c_str());
      stop = true;
      break;
    }
    if (m >= 5 && rss5 == 0) rss5 = rss;
    if (m >= 5) peak_after5 = std::max(peak_after5, rss);
    if (m >= 1) thr_min = std::min(thr_min, thr), thr_max = std::max(thr_max, thr);
    rss_end = rss;
    std::printf("%.1f %.1f %ld %lu %lu %lu %lu\n", m, rss, thr, static_cast<unsigned long>(t.sessions.load()),
                static_cast<unsigned long>(t.frames.load()), static_cast<unsigned long>(t.uploads.load()),
                static_cast<unsigned long>(t.deletes.load()));
    std::fflush(stdout);
  }
  stop = true;
  for (auto& th : threads) th.join();
  std::printf("rss_at_5min_mb %.1f rss_end_mb %.1f end_vs_5min %+.2f%% peak_after_5min_vs_5min %+.2f%%\n", rss5,
              rss_end, rss5 > 0 ? 100 * (rss_end / rss5 - 1) : 0.0, rss5 > 0 ? 100 * (peak_after5 / rss5 - 1) : 0.0);
  std::printf("threads_min %ld threads_max %ld (after the first minute)\n", thr_min, thr_max);
  std::printf("sessions %lu frames %lu uploads %lu deletes %lu\n", static_cast<unsigned long>(t.sessions.load()),
              static_cast<unsigned long>(t.frames.load()), static_cast<unsigned long>(t.uploads.load()),
              static_cast<unsigned long>(t.deletes.load()));
  uint64_t bad = 0;
  for (const auto& [what, n] : t.bad) {
    std::printf("not ok: %s x %lu\n", what.c_str(), static_cast<unsigned long>(n));
    bad += n;
  }
  std::printf("answers that were not a success: %lu\n", static_cast<unsigned long>(bad));
  return bad ? 1 : 0;
}
