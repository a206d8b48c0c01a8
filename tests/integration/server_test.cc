// deltamapd's HTTP server over real sockets on 127.0.0.1:0, with a real
// RocksDB in a temp dir. The client is a small synchronous Beast client.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

#include "../testing/test_util.h"
#include "../unit/api/store_test_util.h"
#include "deltamap/api/rest.h"
#include "deltamap/api/session.h"
#include "deltamap/index/npy.h"
#include "deltamap/server/http_server.h"
#include "deltamap/server/metrics.h"
#include "deltamap/server/process_stats.h"

namespace deltamap::server {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;

struct Reply {
  int status = 0;
  std::string body;
  std::map<std::string, std::string> headers;
  json Json() const { return json::parse(body, nullptr, false); }
};

// One request on a fresh connection. `expect_continue` sends Expect: 100-continue.
Reply Send(uint16_t port, const std::string& method, const std::string& target, const std::string& body = "",
           const std::string& content_type = "application/octet-stream", bool expect_continue = false,
           const std::string& fake_length = "", const std::string& extra_headers = "") {
  net::io_context ioc;
  tcp::socket sock(ioc);
  sock.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  std::string head = method + " " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: " + content_type +
                     "\r\nX-Request-Id: test-" + method + "\r\n";
  head += "Content-Length: " + (fake_length.empty() ? std::to_string(body.size()) : fake_length) + "\r\n";
  if (expect_continue) head += "Expect: 100-continue\r\n";
  head += extra_headers;
  head += "Connection: close\r\n\r\n";
  net::write(sock, net::buffer(head));
  beast::flat_buffer buf;
  if (expect_continue) {
    http::response_parser<http::empty_body> interim;
    http::read_header(sock, buf, interim);
    if (interim.get().result() != http::status::continue_) {  // refused up front (e.g. 413)
      http::response_parser<http::string_body> rest(std::move(interim));
      beast::error_code ec;
      http::read(sock, buf, rest, ec);
      Reply r;
      r.status = static_cast<int>(rest.get().result_int());
      r.body = rest.get().body();
      return r;
    }
  }
  if (fake_length.empty()) net::write(sock, net::buffer(body));
  http::response<http::string_body> res;
  beast::error_code ec;
  http::read(sock, buf, res, ec);
  Reply r;
  if (ec) {
    r.status = -1;
    r.body = "client read failed: " + ec.message();
    return r;
  }
  r.status = static_cast<int>(res.result_int());
  r.body = res.body();
  for (const auto& f : res) r.headers[std::string(f.name_string())] = std::string(f.value());
  return r;
}

struct Server {
  api::testing::TempDir dir;
  std::unique_ptr<api::MapStore> store;
  std::unique_ptr<api::SessionManager> sessions;
  std::unique_ptr<api::RestApi> rest;
  Metrics metrics;
  std::unique_ptr<HttpServer> http;
  std::vector<std::string> logs;
  std::mutex log_mu;
  void Start(const std::string& path, api::RestOptions ro = {}, ServerOptions so = {}) {
    api::MapStoreOptions o;
    o.path = path;
    store = std::move(api::MapStore::Open(o)).value();
    sessions = std::make_unique<api::SessionManager>(*store, api::SessionLimits{});
    ro.max_small_body_bytes = 1 << 20;
    if (!ro.observer) ro.observer = &metrics;
    rest = std::make_unique<api::RestApi>(*store, *sessions, ro);
    so.port = 0;
    so.log_line = [this](const std::string& l) {
      std::lock_guard<std::mutex> g(log_mu);
      logs.push_back(l);
    };
    http = std::make_unique<HttpServer>(*rest, &metrics, so);
    ASSERT_TRUE(http->Start().ok());
  }
  void Stop() {
    http->Shutdown(5);
    http.reset();
    rest.reset();
    sessions.reset();
    store.reset();
  }
  uint16_t port() const { return http->port(); }
};

void WaitReady(uint16_t port, const std::string& map) {
  for (int i = 0; i < 1000; ++i) {
    auto r = Send(port, "GET", "/v1/maps/" + map);
    if (r.Json()["state"] == "ready") return;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  FAIL() << "map never became ready";
}

// Creates map `m` (L = 8, k = 16) and uploads `frames` as traverse `ref`.
void CreateMapWithTraverse(uint16_t port, const index::Matrix& frames) {
  const std::string cfg =
      "{\"dim\": " + std::to_string(frames.dim()) + ", \"delta_length\": 8, \"pca_components\": 16}";
  ASSERT_EQ(Send(port, "PUT", "/v1/maps/m", cfg, "application/json").status, 201);
  ASSERT_EQ(Send(port, "PUT", "/v1/maps/m/traverses/ref", index::EncodeNpy(frames.view()), "application/x-npy").status,
            202);
  WaitReady(port, "m");
}

std::vector<json> StreamSession(uint16_t port, const std::string& map, const index::Matrix& q, size_t batch) {
  auto open = Send(port, "POST", "/v1/maps/" + map + "/sessions", "{}", "application/json");
  EXPECT_EQ(open.status, 201) << open.body;
  const std::string id = open.Json()["session_id"];
  std::vector<json> frames;
  for (size_t off = 0; off < q.rows(); off += batch) {
    const auto r = Send(port, "POST", "/v1/sessions/" + id + "/frames?seq=" + std::to_string(off),
                        index::EncodeNpy(q.view().Slice(off, std::min(batch, q.rows() - off))), "application/x-npy");
    EXPECT_EQ(r.status, 200) << r.body;
    const json body = r.Json();
    for (const auto& f : body["frames"]) frames.push_back(f);
  }
  return frames;
}

TEST(ServerTest, UploadStreamRestartOverRealHttp) {
  Server s;
  s.Start(s.dir.path());
  const auto pair = api::testing::Pair(1200, 48, 51);
  const auto created = Send(s.port(), "PUT", "/v1/maps/m", R"({"dim": 48, "delta_length": 8, "pca_components": 16})",
                            "application/json");
  ASSERT_EQ(created.status, 201) << created.body << " " << (s.logs.empty() ? "" : s.logs.back());
  // Whole traverse, > 1 MB so curl would send Expect: 100-continue: we do too.
  const std::string npy = index::EncodeNpy(pair.reference.view());
  ASSERT_GT(npy.size(), size_t{200000});
  auto up = Send(s.port(), "PUT", "/v1/maps/m/traverses/ref", npy, "application/x-npy", /*expect_continue=*/true);
  ASSERT_EQ(up.status, 202) << up.body;
  EXPECT_EQ(up.headers["X-Request-Id"], "test-PUT");
  WaitReady(s.port(), "m");
  // Sessions (the map's default, the filter) in batches of 1, 7 and 10
  // frames match the in-process pipeline answer for answer, revisions included.
  api::FrameStream ref(s.store->Snapshot("m"), api::SessionOptions{});
  ASSERT_EQ(ref.method(), api::SequenceMethod::kFilter);
  std::vector<api::FrameAnswer> want;
  for (size_t j = 0; j < 200; ++j) ref.PushBatch(index::MatrixView(pair.query.row(j), 1, pair.query.dim()), j, &want);
  ASSERT_GT(want.size(), size_t{300});  // a revision for most centres
  const index::Matrix q = index::Matrix::FromView(pair.query.view().Slice(0, 200));
  for (size_t batch : {1, 7, 10}) {
    const auto got = StreamSession(s.port(), "m", q, batch);
    ASSERT_EQ(got.size(), want.size());
    for (size_t j = 0; j < want.size(); ++j) {
      ASSERT_EQ(got[j]["status"], api::FrameStatusName(want[j].status)) << "batch " << batch << " frame " << j;
      ASSERT_EQ(got[j].value("revised", false), want[j].revised) << "batch " << batch << " answer " << j;
      if (want[j].has_match) {
        ASSERT_EQ(got[j]["match"]["frame"], want[j].frame) << "batch " << batch << " frame " << j;
        ASSERT_EQ(got[j]["centre"], want[j].centre);
      }
    }
  }
  // Oversized Content-Length: 413 before the body is sent.
  auto big = Send(s.port(), "POST", "/v1/sessions/x/frames?seq=0", "", "application/x-npy", true, "2000000000");
  EXPECT_EQ(big.status, 413) << big.body;
  EXPECT_EQ(big.Json()["error"]["code"], "ResourceExhausted");
  // Probes and metrics.
  EXPECT_EQ(Send(s.port(), "GET", "/livez").status, 200);
  EXPECT_EQ(Send(s.port(), "GET", "/readyz").status, 200);
  auto m = Send(s.port(), "GET", "/metrics");
  EXPECT_EQ(m.status, 200);
  EXPECT_NE(
      m.body.find("deltamap_http_requests_total{code=\"200\",method=\"POST\",route=\"/v1/sessions/{id}/frames\"}"),
      std::string::npos)
      << m.body.substr(0, 2000);
  {
    std::lock_guard<std::mutex> g(s.log_mu);
    ASSERT_FALSE(s.logs.empty());
    EXPECT_TRUE(json::parse(s.logs.back(), nullptr, false).contains("request_id"));
  }
  // Restart on the same directory: the map serves and the matches are the same.
  const std::string path = s.dir.path();
  s.Stop();
  Server again;
  again.Start(path);
  const auto after = StreamSession(again.port(), "m", q, 10);
  for (size_t j = 0; j < want.size(); ++j) {
    if (want[j].has_match) {
      ASSERT_EQ(after[j]["match"]["frame"], want[j].frame) << "frame " << j;
    }
  }
  again.Stop();
}

// The value of one series in Prometheus text, or NaN if it is absent.
double Sample(const std::string& text, const std::string& series) {
  const std::string key = "\n" + series + " ";
  const size_t at = ("\n" + text).find(key);
  if (at == std::string::npos) return std::nan("");
  return std::stod(text.substr(at + key.size() - 1));
}

TEST(ServerTest, MetricsExistFromTheStartWithExactCodesOutcomesAndProcessFigures) {
  Server s;
  s.Start(s.dir.path());
  const std::string before = Send(s.port(), "GET", "/metrics").body;
  // Before any request: every route's counters at 0, so increase() sees the
  // first 404 and the first 5xx.
  const std::string map404 = "deltamap_http_requests_total{code=\"404\",method=\"GET\",route=\"/v1/maps/{map}\"}";
  const std::string frames500 =
      "deltamap_http_requests_total{code=\"500\",method=\"POST\",route=\"/v1/sessions/{id}/frames\"}";
  EXPECT_EQ(Sample(before, map404), 0.0) << before.substr(0, 3000);
  EXPECT_EQ(Sample(before, frames500), 0.0);
  EXPECT_EQ(Sample(before, "deltamap_frames_total{kind=\"session\",outcome=\"matched\"}"), 0.0);
  EXPECT_EQ(Sample(before, "deltamap_frames_total{kind=\"session\",outcome=\"warming_up\"}"), 0.0);
  EXPECT_EQ(Sample(before, "deltamap_session_evictions_total"), 0.0);
  EXPECT_EQ(Sample(before, "deltamap_maps{state=\"failed\"}"), 0.0);
  EXPECT_EQ(Sample(before, "deltamap_build_info{api=\"v1\",version=\"unknown\"}"), 1.0);
  EXPECT_GT(Sample(before, "process_resident_memory_bytes"), 1e6);
  EXPECT_GT(Sample(before, "process_open_fds"), 3.0);
  EXPECT_GT(Sample(before, "process_max_fds"), Sample(before, "process_open_fds"));
  EXPECT_GT(Sample(before, "process_start_time_seconds"), 1.7e9);
  EXPECT_GE(Sample(before, "process_cpu_seconds_total"), 0.0);
  // Histograms reach their real ranges.
  EXPECT_EQ(Sample(before, "deltamap_build_duration_seconds_bucket{le=\"3600\"}"), 0.0);
  EXPECT_EQ(Sample(before, "deltamap_match_duration_seconds_bucket{le=\"600\"}"), 0.0);
  EXPECT_EQ(Sample(before, "deltamap_session_batch_duration_seconds_bucket{le=\"0.0001\"}"), 0.0);
  // A 404 counts under its exact code.
  EXPECT_EQ(Send(s.port(), "GET", "/v1/maps/nope").status, 404);
  // A map, a session of 40 frames in batches of 10, a batch match of them.
  const auto p = api::testing::Pair(400, 32, 7);
  CreateMapWithTraverse(s.port(), p.reference);
  index::Matrix q(40, 32);
  std::memcpy(q.data(), p.query.data(), q.rows() * 32 * sizeof(float));
  const auto answers = StreamSession(s.port(), "m", q, 10);
  ASSERT_EQ(
      Send(s.port(), "POST", "/v1/maps/m/match?sequence=seqmatch", index::EncodeNpy(q.view()), "application/x-npy")
          .status,
      200);
  const std::string after = Send(s.port(), "GET", "/metrics").body;
  EXPECT_EQ(Sample(after, map404), 1.0);
  EXPECT_EQ(Sample(after, frames500), 0.0);
  EXPECT_EQ(
      Sample(after, "deltamap_http_requests_total{code=\"200\",method=\"POST\",route=\"/v1/sessions/{id}/frames\"}"),
      4.0);
  EXPECT_EQ(Sample(after, "deltamap_build_duration_seconds_count"), 1.0);
  EXPECT_EQ(Sample(after, "deltamap_session_batch_duration_seconds_count"), 4.0);
  EXPECT_EQ(Sample(after, "deltamap_match_duration_seconds_count"), 1.0);
  // Every frame once, under one outcome: the session's first L-1 warm up.
  double session_frames = 0;
  for (const char* o : {"matched", "low_confidence", "no_match", "warming_up", "stationary"}) {
    session_frames += Sample(after, std::string("deltamap_frames_total{kind=\"session\",outcome=\"") + o + "\"}");
  }
  EXPECT_EQ(session_frames, 40.0);
  size_t warming = 0;
  for (const auto& a : answers) warming += a["status"] == "warming_up" && !a.value("revised", false);
  EXPECT_EQ(Sample(after, "deltamap_frames_total{kind=\"session\",outcome=\"warming_up\"}"), double(warming));
  EXPECT_GT(warming, 0u);
  double match_frames = 0;
  for (const char* o : {"matched", "no_match"}) {
    match_frames += Sample(after, std::string("deltamap_frames_total{kind=\"match\",outcome=\"") + o + "\"}");
  }
  EXPECT_EQ(match_frames, 40.0);
  EXPECT_GT(Sample(after, "deltamap_frames_total{kind=\"match\",outcome=\"matched\"}"), 20.0);
  s.Stop();
}

TEST(ProcessStatsTest, ParsesAStatLineWhoseCommandHasSpacesAndParentheses) {
  StatLine st;
  ASSERT_TRUE(
      ParseStatLine("4242 (my (odd) cmd) S 1 4242 4242 0 -1 4194560 500 0 0 0 123 45 0 0 20 0 3 0 "
                    "98765 104857600 2560 18446744073709551615",
                    &st));
  EXPECT_EQ(st.utime, 123);
  EXPECT_EQ(st.stime, 45);
  EXPECT_EQ(st.starttime, 98765);
  EXPECT_EQ(st.vsize, 104857600);
  EXPECT_EQ(st.rss, 2560);
  EXPECT_FALSE(ParseStatLine("4242 (cmd) S 1 2", &st));
  EXPECT_FALSE(ParseStatLine("no parenthesis", &st));
  const ProcessStats self = ReadProcessStats();
  EXPECT_TRUE(self.ok);
  EXPECT_GT(self.resident_bytes, 0);
}

TEST(ServerTest, ThirtyTwoConcurrentSessionsMatchTheSerialRun) {
  Server s;
  s.Start(s.dir.path());
  const auto pair = api::testing::Pair(1000, 32, 61);
  CreateMapWithTraverse(s.port(), pair.reference);
  const index::Matrix q = index::Matrix::FromView(pair.query.view().Slice(0, 120));
  const auto serial = StreamSession(s.port(), "m", q, 10);
  std::vector<std::vector<json>> results(32);
  std::vector<std::thread> threads;
  for (int t = 0; t < 32; ++t) {
    threads.emplace_back([&, t] { results[static_cast<size_t>(t)] = StreamSession(s.port(), "m", q, 10); });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < 32; ++t) {
    ASSERT_EQ(results[static_cast<size_t>(t)].size(), serial.size()) << "session " << t;
    for (size_t j = 0; j < serial.size(); ++j) {
      ASSERT_EQ(results[static_cast<size_t>(t)][j]["match"], serial[j]["match"]) << "session " << t << " frame " << j;
    }
  }
  s.Stop();
}

TEST(ServerTest, BadInputMatrixOverHttpLeavesTheServerServingAndTheMapIntact) {
  Server s;
  s.Start(s.dir.path());
  const auto pair = api::testing::Pair(600, 32, 71);
  CreateMapWithTraverse(s.port(), pair.reference);
  const std::string before = Send(s.port(), "GET", "/v1/maps/m").body;
  const auto q = pair.query.view();
  const std::string sid = Send(s.port(), "POST", "/v1/maps/m/sessions", "{}", "application/json").Json()["session_id"];
  index::Matrix nan = index::Matrix::FromView(q.Slice(0, 3));
  nan.at(1, 2) = std::numeric_limits<float>::infinity();
  std::string truncated = index::EncodeNpy(q.Slice(0, 3));
  truncated.resize(truncated.size() - 5);
  std::string object_npy = index::EncodeNpy(q.Slice(0, 2));
  object_npy.replace(object_npy.find("'<f4'"), 5, "'|O' ");
  const std::string frames = "/v1/sessions/" + sid + "/frames?seq=";
  struct Case {
    std::string method, target, body, type;
    int status;
  };
  const std::vector<Case> cases = {
      {"POST", frames + "0", index::EncodeNpy(nan.view()), "application/x-npy", 422},
      {"POST", frames + "0", index::EncodeNpy(index::Matrix(2, 31).view()), "application/x-npy", 422},
      {"POST", frames + "0", "", "application/x-npy", 400},
      {"POST", frames + "0", truncated, "application/x-npy", 400},
      {"POST", frames + "0", object_npy, "application/x-npy", 415},
      {"POST", frames + "0", "{\"seq\": 0, \"descriptors\": [[1,2", "application/json", 400},
      {"PUT", "/v1/maps/x", "{\"dim\":", "application/json", 400},
      {"GET", "/v1/maps/unknown", "", "application/json", 404},
      {"POST", "/v1/sessions/unknown/frames?seq=0", index::EncodeNpy(q.Slice(0, 2)), "application/x-npy", 404},
      {"POST", frames + "5", index::EncodeNpy(q.Slice(5, 2)), "application/x-npy", 409},
      {"PUT", "/v1/maps/m/traverses/ref", index::EncodeNpy(q.Slice(0, 20)), "application/x-npy", 409},
  };
  for (const auto& c : cases) {
    const auto r = Send(s.port(), c.method, c.target, c.body, c.type);
    EXPECT_EQ(r.status, c.status) << c.method << " " << c.target << ": " << r.body;
    const json b = r.Json();
    EXPECT_TRUE(b.contains("error") && b["error"].contains("request_id")) << r.body;
  }
  // A 2 GB Content-Length, without and with Expect: 100-continue.
  EXPECT_EQ(Send(s.port(), "PUT", "/v1/maps/m/traverses/big", "", "application/x-npy", false, "2000000000").status,
            413);
  EXPECT_EQ(Send(s.port(), "PUT", "/v1/maps/m/traverses/big", "", "application/x-npy", true, "2000000000").status, 413);
  // A session on a map still empty.
  ASSERT_EQ(Send(s.port(), "PUT", "/v1/maps/e", R"({"dim": 32})", "application/json").status, 201);
  EXPECT_EQ(Send(s.port(), "POST", "/v1/maps/e/sessions", "{}", "application/json").status, 409);
  // Still serving, map unchanged, and the valid batch after all of it works.
  EXPECT_EQ(Send(s.port(), "GET", "/v1/maps/m").body, before);
  EXPECT_EQ(Send(s.port(), "POST", frames + "0", index::EncodeNpy(q.Slice(0, 10)), "application/x-npy").status, 200);
  s.Stop();
}

TEST(ServerTest, ChunkedUploadOverHttpThenGracefulShutdown) {
  Server s;
  s.Start(s.dir.path());
  const auto pair = api::testing::Pair(700, 32, 81);
  ASSERT_EQ(
      Send(s.port(), "PUT", "/v1/maps/m", R"({"dim": 32, "delta_length": 8, "pca_components": 16})", "application/json")
          .status,
      201);
  for (size_t off = 0; off < 700; off += 250) {
    const std::string body = index::EncodeNpy(pair.reference.view().Slice(off, std::min<size_t>(250, 700 - off)));
    const std::string target = "/v1/maps/m/traverses/ref/chunks?offset=" + std::to_string(off);
    const auto r = Send(s.port(), "POST", target, body, "application/x-npy");
    ASSERT_EQ(r.status, 200) << r.body;
    const auto again = Send(s.port(), "POST", target, body, "application/x-npy");  // a retry
    EXPECT_TRUE(again.Json()["duplicate"].get<bool>());
  }
  ASSERT_EQ(Send(s.port(), "POST", "/v1/maps/m/traverses/ref/commit").status, 202);
  WaitReady(s.port(), "m");
  EXPECT_EQ(Send(s.port(), "GET", "/v1/maps/m").Json()["frames"], 693);
  // Shutdown: readiness flips to 503 first (RestApi), then the server stops accepting.
  s.rest->SetShuttingDown();
  EXPECT_EQ(Send(s.port(), "GET", "/readyz").status, 503);
  EXPECT_EQ(Send(s.port(), "GET", "/livez").status, 200);
  const uint16_t port = s.port();
  s.http->Shutdown(5);
  EXPECT_EQ(s.http->in_flight(), 0u);
  net::io_context ioc;
  tcp::socket sock(ioc);
  beast::error_code ec;
  sock.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port), ec);
  EXPECT_TRUE(ec) << "still accepting after shutdown";
  s.Stop();
}

TEST(ServerTest, KeysOverHttp) {
  Server s;
  api::RestOptions ro;
  ro.admin_key = "adm-secret";
  ro.vehicle_key = "veh-secret";
  s.Start(s.dir.path(), ro);
  const std::string body = R"({"dim": 8})";
  EXPECT_EQ(Send(s.port(), "PUT", "/v1/maps/m", body, "application/json").status, 401);
  EXPECT_EQ(
      Send(s.port(), "PUT", "/v1/maps/m", body, "application/json", false, "", "Authorization: Bearer nope\r\n").status,
      401);
  EXPECT_EQ(
      Send(s.port(), "PUT", "/v1/maps/m", body, "application/json", false, "", "Authorization: Bearer veh-secret\r\n")
          .status,
      403);
  EXPECT_EQ(
      Send(s.port(), "PUT", "/v1/maps/m", body, "application/json", false, "", "Authorization: Bearer adm-secret\r\n")
          .status,
      201);
  EXPECT_EQ(
      Send(s.port(), "GET", "/v1/maps/m", "", "application/json", false, "", "Authorization: Bearer veh-secret\r\n")
          .status,
      200);
  EXPECT_EQ(Send(s.port(), "GET", "/readyz").status, 200);  // probes and metrics stay open
  EXPECT_EQ(Send(s.port(), "GET", "/metrics").status, 200);
  s.Stop();
}

}  // namespace
}  // namespace deltamap::server

namespace deltamap::server {
namespace {

// A raw TCP client on loopback, for framing the HTTP client would not send.
class RawConn {
 public:
  explicit RawConn(uint16_t port) {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
    timeval tv{5, 0};
    setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  }
  ~RawConn() { close(fd_); }
  bool connected() const { return connected_; }
  int fd() const { return fd_; }
  void Send(const std::string& s) {
    ASSERT_EQ(::send(fd_, s.data(), s.size(), MSG_NOSIGNAL), static_cast<ssize_t>(s.size()));
  }
  // Everything until the peer closes or 5 s pass.
  std::string ReadAll() {
    std::string out;
    char buf[4096];
    for (;;) {
      const ssize_t n = recv(fd_, buf, sizeof(buf), 0);
      if (n <= 0) break;
      out.append(buf, static_cast<size_t>(n));
      if (out.find("\r\n\r\n") != std::string::npos && out.find("}") != std::string::npos) break;
    }
    return out;
  }

 private:
  int fd_ = -1;
  bool connected_ = false;
};

// Finding 10: malformed framing was closed without a word.
TEST(ServerHardeningTest, MalformedFramingGetsA400BeforeTheClose) {
  Server s;
  s.Start(s.dir.path());
  for (const std::string& bad :
       {std::string("GARBAGE\r\n\r\n"), std::string("GET /livez HTTP/1.1\r\nContent-Length: x\r\n\r\n"),
        // (a route that takes a body: a request refused on its header is answered before its body)
        std::string("POST /v1/maps/m/match HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n")}) {
    RawConn c(s.port());
    ASSERT_TRUE(c.connected());
    c.Send(bad);
    const std::string r = c.ReadAll();
    EXPECT_EQ(r.rfind("HTTP/1.1 400", 0), 0u) << bad << " -> " << r;
    EXPECT_NE(r.find("malformed HTTP request"), std::string::npos) << r;
  }
  EXPECT_EQ(Send(s.port(), "GET", "/livez").status, 200);
  s.Stop();
}

// Found through fuzz_rest: a request id that is not UTF-8 made the access
// log's JSON encoder throw (the server died). Such an id is replaced.
TEST(ServerHardeningTest, ARequestIdThatIsNotUtf8IsReplacedNotFatal) {
  Server s;
  s.Start(s.dir.path());
  RawConn c(s.port());
  ASSERT_TRUE(c.connected());
  c.Send("GET /v1/maps/none HTTP/1.1\r\nHost: x\r\nX-Request-Id: \xff\xfe\"x\r\nConnection: close\r\n\r\n");
  const std::string r = c.ReadAll();
  EXPECT_EQ(r.rfind("HTTP/1.1 404", 0), 0u) << r;
  EXPECT_EQ(r.find("\xff"), std::string::npos) << r;
  EXPECT_EQ(Send(s.port(), "GET", "/livez").status, 200);
  s.Stop();
}

// Finding 10: there was no connection cap.
TEST(ServerHardeningTest, ConnectionsBeyondTheCapGetA503) {
  Server s;
  ServerOptions so;
  so.max_connections = 2;
  s.Start(s.dir.path(), {}, so);
  RawConn a(s.port()), b(s.port());
  ASSERT_TRUE(a.connected() && b.connected());
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // both accepted
  RawConn c(s.port());
  const std::string r = c.ReadAll();
  EXPECT_EQ(r.rfind("HTTP/1.1 503", 0), 0u) << r;
  EXPECT_NE(r.find("too many connections"), std::string::npos) << r;
  a.Send("GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(a.ReadAll().rfind("HTTP/1.1 200", 0), 0u) << "the connections within the cap are served";
  s.Stop();
}

// Finding 10: the read timeout covered the whole body, so a steady slow
// upload was cut. Now it restarts with every piece of the body.
TEST(ServerHardeningTest, ASlowButSteadyBodyIsNotCut) {
  Server s;
  ServerOptions so;
  so.read_timeout_s = 1;
  s.Start(s.dir.path(), {}, so);
  const std::string body = "{\"dim\": 16, \"pad\": \"" + std::string(2000, 'x') + "\"}";
  RawConn c(s.port());
  c.Send(
      "PUT /v1/maps/slow HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nConnection: close\r\n"
      "Content-Length: " +
      std::to_string(body.size()) + "\r\n\r\n");
  for (size_t off = 0; off < body.size(); off += 700) {  // 2.4 s in all, 0.6 s between pieces
    c.Send(body.substr(off, 700));
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
  }
  const std::string r = c.ReadAll();
  EXPECT_EQ(r.rfind("HTTP/1.1 201", 0), 0u) << r;
  // A body that stalls for longer than the timeout is still cut.
  RawConn stall(s.port());
  stall.Send("PUT /v1/maps/stall HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n{\"dim\"");
  const auto t0 = std::chrono::steady_clock::now();
  const std::string cut = stall.ReadAll();
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(cut.find("201"), std::string::npos) << cut;
  EXPECT_LT(waited, 4.0);
  s.Stop();
}

// Reliability III: HEAD was answered 405 with a JSON body, which a
// keep-alive client reads as the start of its next response. HEAD is now GET
// without the body: the same status and headers, Content-Length included.
TEST(ServerHardeningTest, HeadIsAGetWithoutItsBodyAndTheNextResponseIsIntact) {
  Server s;
  s.Start(s.dir.path());
  for (const std::string target : {"/livez", "/v1/maps", "/v1/maps/none"}) {
    const Reply get = Send(s.port(), "GET", target);
    RawConn c(s.port());
    ASSERT_TRUE(c.connected());
    // The same request id as Send()'s GET, so an error body has the same length.
    c.Send("HEAD " + target + " HTTP/1.1\r\nHost: x\r\nX-Request-Id: test-GET\r\n\r\n" +
           "GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    const std::string r = c.ReadAll();
    EXPECT_EQ(r.rfind("HTTP/1.1 " + std::to_string(get.status), 0), 0u) << target << ": " << r;
    const size_t end = r.find("\r\n\r\n");
    ASSERT_NE(end, std::string::npos) << r;
    const std::string head = r.substr(0, end);
    EXPECT_NE(head.find("Content-Length: " + std::to_string(get.body.size())), std::string::npos) << head;
    EXPECT_EQ(r.compare(end + 4, 12, "HTTP/1.1 200"), 0) << target << ": the next response must follow at once: " << r;
    EXPECT_NE(r.find("{\"status\":\"ok\"}", end), std::string::npos) << r;
  }
  s.Stop();
}

// Reliability III: paths were percent-decoded twice (the server, then the
// router), so "small%2Fsessions" became two segments and opened a session on
// map "small". Now only the router decodes, one segment at a time.
TEST(ServerHardeningTest, AnEscapedSlashStaysInsideItsSegment) {
  Server s;
  s.Start(s.dir.path());
  const index::SyntheticPair pair = api::testing::Pair(300, 32, 5);
  CreateMapWithTraverse(s.port(), pair.reference);
  const Reply escaped = Send(s.port(), "POST", "/v1/maps/m%2Fsessions", "{}", "application/json");
  EXPECT_EQ(escaped.status, 405) << escaped.body << ": map 'm/sessions' takes no POST";
  EXPECT_EQ(Send(s.port(), "GET", "/v1/sessions").Json()["sessions"].size(), 0u) << "no session was opened";
  EXPECT_EQ(Send(s.port(), "POST", "/v1/maps/m/sessions", "{}", "application/json").status, 201);
  EXPECT_EQ(Send(s.port(), "GET", "/v1/maps/%6D").status, 200) << "an escaped letter still names map 'm'";
  s.Stop();
}

// Reliability III: an upload body (up to 256 MiB) was read before its key was
// checked, and "Expect: 100-continue" got "100 Continue" from anyone. The
// route and key are now checked on the header: a refused upload gets its 401
// at once, never 100 Continue, and its body is not waited for.
TEST(ServerHardeningTest, AnUploadWithoutTheKeyIsRefusedBeforeItsBody) {
  Server s;
  api::RestOptions ro;
  ro.admin_key = "admin-secret";
  s.Start(s.dir.path(), ro);
  const std::string head =
      "PUT /v1/maps/m/traverses/ref HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-npy\r\n"
      "Content-Length: 100000000\r\n";
  for (const bool expect : {true, false}) {
    RawConn c(s.port());
    ASSERT_TRUE(c.connected());
    c.Send(head + (expect ? "Expect: 100-continue\r\n" : "") + "\r\n" + std::string(expect ? 0 : 4096, 'x'));
    // (The body never comes: an answer that waited for it would not arrive
    // before ReadAll gives up.)
    const std::string r = c.ReadAll();
    EXPECT_EQ(r.rfind("HTTP/1.1 401", 0), 0u) << "expect " << expect << ": " << r;
    EXPECT_EQ(r.find("100 Continue"), std::string::npos) << r;
  }
  // With the key the same upload is let in (100 Continue, then the body).
  RawConn ok(s.port());
  ok.Send(head + "Authorization: Bearer admin-secret\r\nExpect: 100-continue\r\n\r\n");
  char buf[64] = {};
  ASSERT_GT(recv(ok.fd(), buf, sizeof(buf) - 1, 0), 0);
  EXPECT_EQ(std::string(buf).rfind("HTTP/1.1 100", 0), 0u) << buf;
  // A refused request without a body keeps its connection: the next one is served.
  RawConn keep(s.port());
  keep.Send("GET /v1/sessions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer wrong\r\n\r\n"
            "GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  std::string two;
  for (ssize_t n = 1; n > 0 && two.find("{\"status\":\"ok\"}") == std::string::npos;) {
    n = recv(keep.fd(), buf, sizeof(buf), 0);
    if (n > 0) two.append(buf, static_cast<size_t>(n));
  }
  EXPECT_EQ(two.rfind("HTTP/1.1 401", 0), 0u) << two;
  EXPECT_NE(two.find("{\"status\":\"ok\"}"), std::string::npos) << two;
  s.Stop();
}


// Sends `prefix`, then up to `n` bytes of `fill` in 64 KiB pieces, stopping
// when the server closes (a bounded server reads a little and answers).
void Flood(const RawConn& c, const std::string& prefix, char fill, size_t n) {
  ::send(c.fd(), prefix.data(), prefix.size(), MSG_NOSIGNAL);
  const std::string piece(64 * 1024, fill);
  for (size_t sent = 0; sent < n; sent += piece.size()) {
    if (::send(c.fd(), piece.data(), piece.size(), MSG_NOSIGNAL) <= 0) break;
  }
}

// Reliability III, finding 1: a chunk line (size and extensions) or a
// trailer without its CRLF grew the connection's buffer without bound, on
// any route and with no key; the connection stayed open with no answer.
// The buffer is now capped and chunk extensions are refused above 1 KiB.
TEST(ServerHardeningTest, AChunkLineOrTrailerCannotGrowTheBuffer) {
  Server s;
  s.Start(s.dir.path());
  const std::string head = "GET /livez HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n";
  for (const std::string& prefix : {head + "1;e=", head + "1\r\nx\r\n0\r\nX-Trailer: "}) {
    RawConn c(s.port());
    ASSERT_TRUE(c.connected());
    Flood(c, prefix, 'a', size_t{8} << 20);  // no CRLF, ever
    const std::string r = c.ReadAll();
    EXPECT_EQ(r.rfind("HTTP/1.1 400", 0), 0u) << r.substr(0, 300);
    EXPECT_NE(r.find("a chunk line or trailer exceeds"), std::string::npos) << r.substr(0, 300);
  }
  // An extension that fits the buffer is still refused above 1 KiB.
  RawConn ext(s.port());
  ext.Send(head + "1;e=" + std::string(2000, 'a') + "\r\nx\r\n0\r\n\r\n");
  const std::string r = ext.ReadAll();
  EXPECT_EQ(r.rfind("HTTP/1.1 400", 0), 0u) << r;
  EXPECT_NE(r.find("chunk extensions of more than 1024 bytes"), std::string::npos) << r;
  // A short extension is allowed (RFC 9112 says to ignore what is not understood).
  RawConn small(s.port());
  small.Send(head + "1;e=1\r\nx\r\n0\r\n\r\n");
  EXPECT_EQ(small.ReadAll().rfind("HTTP/1.1 200", 0), 0u);
  s.Stop();
}

// Reliability III, finding 1: the read timer restarted with every piece, so
// a body trickling in forever held its connection forever. The whole request
// now has a deadline (408), while a body that merely keeps coming within it
// is still served (ASlowButSteadyBodyIsNotCut).
TEST(ServerHardeningTest, ARequestHasOneDeadlineNotATimerResetByEachByte) {
  Server s;
  ServerOptions so;
  so.read_timeout_s = 1;
  so.request_timeout_s = 2;
  s.Start(s.dir.path(), {}, so);
  RawConn c(s.port());
  c.Send("PUT /v1/maps/drip HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n");
  const auto t0 = std::chrono::steady_clock::now();
  std::string r;
  std::thread drip([&c] {
    for (int i = 0; i < 12; ++i) {  // a byte every 0.4 s: never a stall
      if (::send(c.fd(), " ", 1, MSG_NOSIGNAL) <= 0) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(400));
    }
  });
  r = c.ReadAll();
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  drip.join();
  EXPECT_EQ(r.rfind("HTTP/1.1 408", 0), 0u) << r;
  EXPECT_NE(r.find("did not arrive within 2 s"), std::string::npos) << r;
  EXPECT_LT(waited, 3.5);
  s.Stop();
}

// Reliability III: one address could hold any number of unfinished headers
// (each up to the header limit) on as many connections. What they hold is
// now capped per address; a complete request from it is still served.
TEST(ServerHardeningTest, UnfinishedHeadersAreCappedPerAddress) {
  Server s;
  ServerOptions so;
  so.max_preauth_bytes_per_address = 64 * 1024;
  s.Start(s.dir.path(), {}, so);
  std::vector<std::unique_ptr<RawConn>> conns;
  const std::string partial = "GET /livez HTTP/1.1\r\nHost: x\r\nX-Pad: " + std::string(12000, 'p');
  int refused = 0;
  for (int i = 0; i < 8; ++i) {
    conns.push_back(std::make_unique<RawConn>(s.port()));
    conns.back()->Send(partial);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  for (auto& c : conns) {
    timeval tv{0, 300000};
    setsockopt(c->fd(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    const std::string r = c->ReadAll();
    if (r.rfind("HTTP/1.1 429", 0) == 0) {
      ++refused;
      EXPECT_NE(r.find("unfinished request headers from 127.0.0.1 exceed 65536 bytes"), std::string::npos) << r;
    } else {
      EXPECT_EQ(r, "") << "the others wait for the rest of their header";
    }
  }
  EXPECT_EQ(refused, 3) << "5 x 12000 bytes fit in 64 KiB, the 6th does not";
  EXPECT_EQ(Send(s.port(), "GET", "/livez").status, 200);
  conns.clear();
  s.Stop();
}

// Reliability III: heavy work had no admission; now a batch match that can
// never fit the work memory budget is 413 naming its estimate, and one that
// finds the queue full is 429 with Retry-After.
TEST(ServerHardeningTest, HeavyWorkIsAdmittedByItsEstimate) {
  Server s;
  ServerOptions so;
  so.heavy_memory_bytes = 64 * 1024;
  s.Start(s.dir.path(), {}, so);
  const index::SyntheticPair pair = api::testing::Pair(300, 32, 5);
  CreateMapWithTraverse(s.port(), pair.reference);
  const std::string q = index::EncodeNpy(pair.query.view().Slice(0, 200));
  const Reply big = Send(s.port(), "POST", "/v1/maps/m/match", q);
  EXPECT_EQ(big.status, 413) << big.body;
  EXPECT_NE(big.body.find("200 frames x 10 candidates on 293 rows"), std::string::npos) << big.body;
  EXPECT_NE(big.body.find("--work-memory"), std::string::npos) << big.body;
  const Reply small = Send(s.port(), "POST", "/v1/maps/m/match", index::EncodeNpy(pair.query.view().Slice(0, 8)));
  EXPECT_EQ(small.status, 200) << small.body << ": a small one fits";
  s.Stop();
}

TEST(ServerHardeningTest, AFullWorkQueueIsA429WithRetryAfter) {
  Server s;
  ServerOptions so;
  so.heavy_queue = 1;
  s.Start(s.dir.path(), {}, so);
  const index::Matrix ref = ::deltamap::testing::Gaussian(3000, 16, 1);
  CreateMapWithTraverse(s.port(), ref);
  std::string vel;
  for (int i = 0; i < 16; ++i) vel += (i ? "," : "") + std::to_string(0.25 + 0.25 * i);
  const std::string heavy = "/v1/maps/m/match?seqmatch_length=1000&candidates=1000&velocities=" + vel;
  const std::string q = index::EncodeNpy(::deltamap::testing::Gaussian(150, 16, 2).view());
  const std::string req = "POST " + heavy + " HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-npy\r\nContent-Length: " +
                          std::to_string(q.size()) + "\r\n\r\n" + q;
  RawConn running(s.port()), queued(s.port());
  running.Send(req);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  queued.Send(req);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const Reply full = Send(s.port(), "POST", heavy, q);
  EXPECT_EQ(full.status, 429) << full.body;
  EXPECT_NE(full.body.find("the work queue is full (1 waiting, --work-queue)"), std::string::npos) << full.body;
  EXPECT_TRUE(full.headers.count("Retry-After")) << full.body;
  EXPECT_EQ(Send(s.port(), "GET", "/livez").status, 200);
  s.Stop();  // the two still admitted stop at the end of the grace (5 s)
}

}  // namespace
}  // namespace deltamap::server
