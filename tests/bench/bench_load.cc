// Load generator for deltamapd: N concurrent vehicle sessions, each on its
// own keep-alive connection, posting B-frame .npy batches of D-dimensional
// route-like frames for a fixed time. Reports frames/s and batch latency
// percentiles, and the server's resident memory when given its pid.
//
//   bench_load --port 8080 --map bench [--sessions 64] [--batch 10] [--dim 4096] [--seconds 30] [--server-pid PID]
//
// Loopback only: the target is 127.0.0.1.
#include <utility>  // before Asio: Boost 1.74 awaitable.hpp uses std::exchange

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <thread>
#include <vector>

#include "bench_common.h"
#include "deltamap/index/npy.h"

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using namespace deltamap;

namespace {

std::string Post(beast::tcp_stream& s, const std::string& target, const std::string& body, const std::string& type,
                 int* status) {
  http::request<http::string_body> req{http::verb::post, target, 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::content_type, type);
  req.keep_alive(true);
  req.body() = body;
  req.prepare_payload();
  http::write(s, req);
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(s, buf, res);
  *status = static_cast<int>(res.result_int());
  return res.body();
}

double RssMbOf(const std::string& pid) {
  std::ifstream f("/proc/" + pid + "/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atof(line.c_str() + 6) / 1024.0;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const int port = std::stoi(bench::Flag(argc, argv, "--port", "8080"));
  const std::string map = bench::Flag(argc, argv, "--map", "bench");
  const int sessions = std::stoi(bench::Flag(argc, argv, "--sessions", "64"));
  const size_t batch = std::stoul(bench::Flag(argc, argv, "--batch", "10"));
  const size_t dim = std::stoul(bench::Flag(argc, argv, "--dim", "4096"));
  const double seconds = std::stod(bench::Flag(argc, argv, "--seconds", "30"));
  const std::string pid = bench::Flag(argc, argv, "--server-pid", "");
  std::atomic<uint64_t> frames{0}, errors{0};
  std::mutex mu;
  std::vector<double> latencies;
  const double t_end = bench::Now() + seconds;
  std::vector<std::thread> threads;
  for (int t = 0; t < sessions; ++t) {
    threads.emplace_back([&, t] {
      try {
        net::io_context ioc;
        beast::tcp_stream s(ioc);
        s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
        int status = 0;
        const std::string open = Post(s, "/v1/maps/" + map + "/sessions", "{}", "application/json", &status);
        const size_t a = open.find("\"session_id\":\""), b = open.find('"', a + 14);
        if (status != 201 || a == std::string::npos) throw std::runtime_error("open failed: " + open);
        const std::string id = open.substr(a + 14, b - a - 14);
        bench::RouteGenerator gen(dim, 99);  // the same route as the map
        index::Matrix f;
        for (int skip = 0; skip < t * 37; ++skip) gen.Next(&f, 1);  // vehicles at different places
        std::vector<double> mine;
        uint64_t seq = 0;
        while (bench::Now() < t_end) {
          gen.Next(&f, batch);
          const std::string body = index::EncodeNpy(f.view());
          const double t0 = bench::Now();
          Post(s, "/v1/sessions/" + id + "/frames?seq=" + std::to_string(seq), body, "application/x-npy", &status);
          mine.push_back(bench::Now() - t0);
          if (status != 200) ++errors;
          seq += batch;
          frames += batch;
        }
        std::lock_guard<std::mutex> l(mu);
        latencies.insert(latencies.end(), mine.begin(), mine.end());
      } catch (const std::exception& e) {
        ++errors;
        std::fprintf(stderr, "session %d: %s\n", t, e.what());
      }
    });
  }
  double peak_rss = 0;
  while (bench::Now() < t_end) {
    if (!pid.empty()) peak_rss = std::max(peak_rss, RssMbOf(pid));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  for (auto& th : threads) th.join();
  std::sort(latencies.begin(), latencies.end());
  auto pct = [&](double p) {
    return latencies.empty() ? 0.0 : latencies[std::min(latencies.size() - 1, static_cast<size_t>(p * latencies.size()))];
  };
  std::printf("sessions %d, batch %zu frames of %zu-D, %.0f s\n", sessions, batch, dim, seconds);
  std::printf("throughput    %8.0f frames/s (%llu frames, %llu errors)\n", static_cast<double>(frames) / seconds,
              static_cast<unsigned long long>(frames.load()), static_cast<unsigned long long>(errors.load()));
  std::printf("batch latency p50 %.1f ms  p95 %.1f ms  p99 %.1f ms\n", pct(0.5) * 1e3, pct(0.95) * 1e3, pct(0.99) * 1e3);
  if (!pid.empty()) std::printf("server RSS    %8.0f MB (peak seen)\n", peak_rss);
  return errors ? 1 : 0;
}
