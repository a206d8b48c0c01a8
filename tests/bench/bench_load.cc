// Load generator for deltamapd: N concurrent vehicle sessions, each on its
// own keep-alive connection, posting B-frame .npy batches for a fixed time.
//
// Vehicles replay one query route: the map's route (bench_store's seed)
// under another condition (a fixed offset plus per-frame noise), each
// vehicle starting at a different place. The route is generated before the
// clock starts, so the generator spends its CPU on HTTP, not on random
// numbers. A vehicle that reaches the end of the route closes its session
// and starts again on a new one.
//
// Open loop (--rate F): vehicles post at a combined F frames/s, like cameras
// do, and a batch's latency is measured from when it was due, not when it was
// sent (so a slow server cannot hide its queue). Closed loop (--rate 0): each
// vehicle posts its next batch as soon as it has an answer; that measures
// saturation throughput, and its latency is mostly queueing by construction.
//
// Reports frames/s, batch latency percentiles, the fraction of matched frames
// within +-2 of the true reference frame, and the server's RSS and CPU time
// per frame when given its pid.
//
//   bench_load --port 8080 --map bench [--sessions 64] [--batch 10] [--dim 4096]
//              [--seconds 30] [--rate 0] [--route-frames 4000] [--noise 0.3]
//              [--session-json '{}'] [--warmup 2] [--trace FILE] [--server-pid PID]
//
// Latency is reported over all batches and over those due after --warmup
// seconds: all 64 vehicles open their sessions in the same instant, and each
// needs a few frames of global search before it is localised, a start-up
// burst no fleet produces.
//
// Loopback only: the target is 127.0.0.1.
#include <unistd.h>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <tuple>
#include <vector>

#include "bench_common.h"
#include "deltamap/clients/http_client.h"
#include "deltamap/index/npy.h"

using namespace deltamap;

namespace {

// A POST on the vehicle's keep-alive connection; a lost connection is fatal
// for the benchmark (it would hide a server failure).
std::string Post(clients::HttpClient& c, const std::string& target, const std::string& body, const std::string& type,
                 int* status) {
  auto r = c.Request("POST", target, body, type);
  if (!r.ok()) throw std::runtime_error(r.status().message());
  *status = r->status;
  return std::move(r->body);
}

double RssMbOf(const std::string& pid) { return std::max(0.0, bench::ProcStatusField(pid, "VmRSS:")) / 1024.0; }

// utime + stime of a process, in seconds.
double CpuSecondsOf(const std::string& pid) {
  std::ifstream f("/proc/" + pid + "/stat");
  std::string all((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const size_t close = all.rfind(')');
  if (close == std::string::npos) return 0;
  std::vector<std::string> fields;
  std::string cur;
  for (size_t i = close + 2; i < all.size(); ++i) {
    if (all[i] == ' ') {
      fields.push_back(cur);
      cur.clear();
    } else {
      cur += all[i];
    }
  }
  if (fields.size() < 13) return 0;  // fields[11], [12] = utime, stime (stat fields 14, 15)
  return (std::stod(fields[11]) + std::stod(fields[12])) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// Counts frames whose match lies within +-2 of the truth (route frame
// `start + centre`). The answer is our own server's compact JSON.
void Score(const std::string& body, int64_t start, uint64_t* matched, uint64_t* correct) {
  size_t pos = 0;
  while ((pos = body.find("\"centre\":", pos)) != std::string::npos) {
    pos += 9;
    const int64_t centre = std::atoll(body.c_str() + pos);
    const size_t next = body.find("\"centre\":", pos);
    const size_t fr = body.find("\"frame\":", pos);
    if (centre < 0 || fr == std::string::npos || (next != std::string::npos && fr > next)) continue;
    const int64_t frame = std::atoll(body.c_str() + fr + 8);
    ++*matched;
    *correct += std::llabs(frame - (start + centre)) <= 2;
  }
}

std::string OpenSession(clients::HttpClient& s, const std::string& map, const std::string& options) {
  int status = 0;
  const std::string open = Post(s, "/v1/maps/" + map + "/sessions", options, "application/json", &status);
  const size_t a = open.find("\"session_id\":\""), b = open.find('"', a + 14);
  if (status != 201 || a == std::string::npos) throw std::runtime_error("open failed: " + open);
  return open.substr(a + 14, b - a - 14);
}

}  // namespace

int main(int argc, char** argv) {
  const int port = std::stoi(bench::Flag(argc, argv, "--port", "8080"));
  const std::string map = bench::Flag(argc, argv, "--map", "bench");
  const int sessions = std::stoi(bench::Flag(argc, argv, "--sessions", "64"));
  const size_t batch = std::stoul(bench::Flag(argc, argv, "--batch", "10"));
  const size_t dim = std::stoul(bench::Flag(argc, argv, "--dim", "4096"));
  const double seconds = std::stod(bench::Flag(argc, argv, "--seconds", "30"));
  const double rate = std::stod(bench::Flag(argc, argv, "--rate", "0"));
  const size_t route_frames = std::stoul(bench::Flag(argc, argv, "--route-frames", "4000"));
  const float noise = std::stof(bench::Flag(argc, argv, "--noise", "0.3"));
  const std::string options = bench::Flag(argc, argv, "--session-json", "{}");
  const std::string pid = bench::Flag(argc, argv, "--server-pid", "");
  const double warmup = std::stod(bench::Flag(argc, argv, "--warmup", "2"));
  const std::string trace_path = bench::Flag(argc, argv, "--trace", "");  // "due_s latency_ms vehicle" per batch
  const size_t spacing = 37;  // route frames between neighbouring vehicles' starts
  if (route_frames < spacing * sessions + 10 * batch) {
    std::fprintf(stderr, "--route-frames must be at least %zu\n", spacing * sessions + 10 * batch);
    return 2;
  }
  std::fprintf(stderr, "generating a %zu-frame query route...\n", route_frames);
  const index::Matrix route = bench::QueryRoute(dim, 99, route_frames, 1.0f, noise);
  std::atomic<uint64_t> frames{0}, errors{0}, matched{0}, correct{0}, restarts{0};
  std::mutex mu;
  std::vector<double> latencies, steady;  // all batches; batches due after the warm-up
  std::vector<std::tuple<double, double, int>> trace;
  const double t_start = bench::Now() + 0.5;  // every vehicle connected first
  const double t_end = t_start + seconds;
  // Open loop: vehicle t's batch i is due at t_start + (t / sessions + i) * period.
  const double period = rate > 0 ? static_cast<double>(batch) * sessions / rate : 0;
  std::vector<std::thread> threads;
  for (int t = 0; t < sessions; ++t) {
    threads.emplace_back([&, t] {
      try {
        auto client = clients::HttpClient::Create("http://127.0.0.1:" + std::to_string(port));
        if (!client.ok()) throw std::runtime_error(client.status().message());
        clients::HttpClient& s = **client;
        const int64_t start = static_cast<int64_t>(spacing) * t;
        std::string id = OpenSession(s, map, options);
        std::vector<double> mine, mine_steady;
        std::vector<std::tuple<double, double, int>> my_trace;
        uint64_t seq = 0, my_matched = 0, my_correct = 0;
        int status = 0;
        while (bench::Now() < t_start) std::this_thread::sleep_for(std::chrono::milliseconds(1));
        for (uint64_t i = 0;; ++i) {
          double due = bench::Now();
          if (period > 0) {
            due = t_start + (static_cast<double>(t) / sessions + static_cast<double>(i)) * period;
            const double wait = due - bench::Now();
            if (wait > 0) std::this_thread::sleep_for(std::chrono::duration<double>(wait));
          }
          if (due >= t_end) break;
          if (static_cast<size_t>(start) + seq + batch > route.rows()) {  // end of the route: a new drive
            id = OpenSession(s, map, options);
            seq = 0;
            ++restarts;
          }
          const std::string body = index::EncodeNpy(route.view().Slice(static_cast<size_t>(start) + seq, batch));
          const std::string answer =
              Post(s, "/v1/sessions/" + id + "/frames?seq=" + std::to_string(seq), body, "application/x-npy", &status);
          mine.push_back(bench::Now() - due);
          if (due >= t_start + warmup) mine_steady.push_back(mine.back());
          if (!trace_path.empty()) my_trace.emplace_back(due - t_start, mine.back() * 1e3, t);
          if (status != 200) {
            ++errors;
          } else {
            Score(answer, start, &my_matched, &my_correct);
          }
          seq += batch;
          frames += batch;
        }
        matched += my_matched;
        correct += my_correct;
        std::lock_guard<std::mutex> l(mu);
        latencies.insert(latencies.end(), mine.begin(), mine.end());
        steady.insert(steady.end(), mine_steady.begin(), mine_steady.end());
        trace.insert(trace.end(), my_trace.begin(), my_trace.end());
      } catch (const std::exception& e) {
        ++errors;
        std::fprintf(stderr, "session %d: %s\n", t, e.what());
      }
    });
  }
  double peak_rss = 0, cpu0 = 0;
  while (bench::Now() < t_start) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  if (!pid.empty()) cpu0 = CpuSecondsOf(pid);
  while (bench::Now() < t_end) {
    if (!pid.empty()) peak_rss = std::max(peak_rss, RssMbOf(pid));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  const double cpu = pid.empty() ? 0 : CpuSecondsOf(pid) - cpu0;
  for (auto& th : threads) th.join();
  std::sort(latencies.begin(), latencies.end());
  std::sort(steady.begin(), steady.end());
  if (!trace_path.empty()) {
    std::sort(trace.begin(), trace.end());
    std::ofstream tf(trace_path);
    for (const auto& [due, ms, v] : trace) tf << due << " " << ms << " " << v << "\n";
  }
  auto pct_of = [](const std::vector<double>& v, double p) {
    return v.empty() ? 0.0 : v[std::min(v.size() - 1, static_cast<size_t>(p * v.size()))];
  };
  auto pct = [&](double p) { return pct_of(latencies, p); };
  std::printf(
      "sessions %d, batch %zu frames of %zu-D, %.0f s, %s\n", sessions, batch, dim, seconds,
      rate > 0 ? ("open loop at " + std::to_string(static_cast<int>(rate)) + " frames/s").c_str() : "closed loop");
  std::printf("throughput    %8.0f frames/s (%llu frames, %llu errors, %llu route restarts)\n",
              static_cast<double>(frames) / seconds, static_cast<unsigned long long>(frames.load()),
              static_cast<unsigned long long>(errors.load()), static_cast<unsigned long long>(restarts.load()));
  std::printf("batch latency p50 %.1f ms  p95 %.1f ms  p99 %.1f ms  max %.1f ms\n", pct(0.5) * 1e3, pct(0.95) * 1e3,
              pct(0.99) * 1e3, latencies.empty() ? 0.0 : latencies.back() * 1e3);
  std::printf(
      "  after %.0f s  p50 %.1f ms  p95 %.1f ms  p99 %.1f ms  max %.1f ms  (every vehicle past its first batches)\n",
      warmup, pct_of(steady, 0.5) * 1e3, pct_of(steady, 0.95) * 1e3, pct_of(steady, 0.99) * 1e3,
      steady.empty() ? 0.0 : steady.back() * 1e3);
  std::printf("matches       %8.3f within +-2 frames (%llu matched frames)\n",
              matched ? static_cast<double>(correct) / static_cast<double>(matched) : 0.0,
              static_cast<unsigned long long>(matched.load()));
  if (!pid.empty()) {
    std::printf("server RSS    %8.0f MB (peak seen)\n", peak_rss);
    std::printf("server CPU    %8.1f %% of one core, %.3f ms per frame\n", 100.0 * cpu / seconds,
                frames ? 1e3 * cpu / static_cast<double>(frames) : 0.0);
  }
  return errors ? 1 : 0;
}
