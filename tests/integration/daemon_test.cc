// The real deltamapd binary as an operator runs it: keys from files, the
// metrics key, the start-up warnings, and SIGTERM while builds run.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <thread>

#include <fstream>
#include <sstream>
#include <string>

#include "../testing/server_process.h"
#include "../testing/temp_dir.h"
#include "../testing/test_util.h"
#include "deltamap/clients/http_client.h"
#include "deltamap/index/npy.h"

namespace {

namespace dc = deltamap::clients;
using deltamap::testing::ServerProcess;
using deltamap::testing::TempDir;

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

void WriteText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

std::unique_ptr<dc::HttpClient> Client(const ServerProcess& s, const std::string& key = "") {
  auto c = dc::HttpClient::Create(s.url(), key);
  EXPECT_TRUE(c.ok());
  return std::move(c).value();
}

TEST(DaemonTest, KeysFromFilesStayOutOfTheCommandLineAndTheLog) {
  TempDir d("deltamap_daemon");
  WriteText(d.path("admin.key"), "adm-secret-123\n");
  WriteText(d.path("vehicle.key"), "veh-secret-456\n");
  WriteText(d.path("metrics.key"), "met-secret-789");
  ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(),
                  {"--admin-key-file", d.path("admin.key"), "--vehicle-key-file", d.path("vehicle.key"),
                   "--metrics-key-file", d.path("metrics.key")});
  ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
  const std::string cmdline = Slurp("/proc/" + std::to_string(s.pid()) + "/cmdline");
  EXPECT_EQ(cmdline.find("secret"), std::string::npos);
  auto admin = Client(s, "adm-secret-123");
  auto vehicle = Client(s, "veh-secret-456");
  auto nokey = Client(s);
  auto r = admin->Request("PUT", "/v1/maps/m", R"({"dim": 8})", "application/json");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, 201) << r->body;
  EXPECT_EQ(vehicle->Request("PUT", "/v1/maps/n", R"({"dim": 8})", "application/json")->status, 403);
  EXPECT_EQ(vehicle->Request("GET", "/v1/maps/m")->status, 200);
  EXPECT_EQ(nokey->Request("GET", "/v1/maps/m")->status, 401);
  // /metrics needs its own key.
  EXPECT_EQ(nokey->Request("GET", "/metrics")->status, 401);
  EXPECT_EQ(vehicle->Request("GET", "/metrics")->status, 401);
  auto m = Client(s, "met-secret-789")->Request("GET", "/metrics");
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->status, 200);
  EXPECT_NE(m->body.find("deltamap_http_requests_total"), std::string::npos);
  s.Stop();
  const std::string log = Slurp(s.log_path());
  EXPECT_EQ(log.find("secret"), std::string::npos) << log;
  EXPECT_NE(log.find("<redacted>"), std::string::npos);
}

TEST(DaemonTest, AVehicleOnlyServerSaysAdminRoutesAreClosed) {
  TempDir d("deltamap_daemon");
  ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(), {"--vehicle-key", "v"});
  ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
  auto r = Client(s, "v")->Request("PUT", "/v1/maps/m", R"({"dim": 8})", "application/json");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, 403) << r->body;
  EXPECT_NE(Slurp(s.log_path()).find("admin routes (map writes and deletes) are closed"), std::string::npos);
}

TEST(DaemonTest, ABadKeyFileStopsStartWithAClearMessage) {
  TempDir d("deltamap_daemon");
  WriteText(d.path("empty.key"), "\n");
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"--admin-key-file", d.path("empty.key")},
        std::vector<std::string>{"--admin-key-file", d.path("missing.key")},
        std::vector<std::string>{"--admin-key", "a", "--admin-key-file", d.path("empty.key")}}) {
    ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(), args);
    EXPECT_EQ(s.port(), 0);
    const int st = s.Stop(SIGKILL);
    EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 2) << st;
    EXPECT_NE(Slurp(s.log_path()).find("key-file"), std::string::npos) << Slurp(s.log_path());
  }
}

// Finding 5: SIGTERM during a build closed the store under the build thread.
// Now shutdown lets queued and running builds finish, exits 0, and every
// accepted commit is served after a restart.
// Polls GET /v1/maps/{map} until its body contains `needle` (30 s at most).
std::string WaitForStatus(dc::HttpClient& c, const std::string& map, const std::string& needle) {
  std::string body;
  for (int i = 0; i < 3000; ++i) {
    auto r = c.Request("GET", "/v1/maps/" + map);
    if (r.ok()) body = r->body;
    if (body.find(needle) != std::string::npos) return body;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ADD_FAILURE() << "map " << map << " never showed " << needle << ": " << body;
  return body;
}

// Finding 5: SIGTERM during a build used to close the store under it
// (segfault). Now the build is cancelled at its next step, the process exits
// 0, and the map serves its last published generation with the cancelled
// traverse still staged, so committing it again after the restart works.
TEST(DaemonTest, SigtermCancelsABuildAndTheMapKeepsItsLastGeneration) {
  TempDir d("deltamap_daemon");
  const auto frames = deltamap::testing::Gaussian(12000, 256, 3);
  const std::string body = deltamap::index::EncodeNpy(frames.view());
  std::string before;
  {
    ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string());
    ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
    auto c = Client(s);
    // FLANN k-means with many iterations: each build takes a noticeable time.
    const std::string cfg = R"({"dim": 256, "pca_components": 64, "index": "flann", "flann": {"iterations": 40}})";
    ASSERT_EQ(c->Request("PUT", "/v1/maps/m", cfg, "application/json")->status, 201);
    ASSERT_EQ(c->Request("PUT", "/v1/maps/m/traverses/t0", body, "application/x-npy")->status, 202);
    before = WaitForStatus(*c, "m", "\"state\":\"ready\"");
    ASSERT_EQ(c->Request("PUT", "/v1/maps/m/traverses/t1", body, "application/x-npy")->status, 202);
    WaitForStatus(*c, "m", "\"state\":\"building\"");
    // A second upload meanwhile is refused at once, not queued behind the build.
    auto refused = c->Request("PUT", "/v1/maps/m/traverses/t2", body, "application/x-npy");
    ASSERT_TRUE(refused.ok());
    EXPECT_EQ(refused->status, 409) << refused->body;
    const int st = s.Stop(SIGTERM);
    ASSERT_TRUE(WIFEXITED(st)) << "deltamapd died of signal " << WTERMSIG(st) << "\n" << Slurp(s.log_path());
    EXPECT_EQ(WEXITSTATUS(st), 0) << Slurp(s.log_path());
    EXPECT_NE(Slurp(s.log_path()).find("cancelling builds"), std::string::npos) << "SIGTERM came after the build";
  }
  ServerProcess again(DELTAMAP_SERVER_BIN, d.root().string());
  ASSERT_GT(again.port(), 0) << Slurp(again.log_path());
  auto c = Client(again);
  const std::string after = WaitForStatus(*c, "m", "\"state\"");
  auto generation = [](const std::string& b) { return b.substr(b.find("\"generation\""), 16); };
  EXPECT_EQ(generation(after), generation(before)) << after;
  EXPECT_EQ(after.find("\"name\":\"t1\""), std::string::npos) << "t1 was published: " << after;
  EXPECT_NE(after.find("\"t1\""), std::string::npos) << "t1 is no longer staged: " << after;
  ASSERT_EQ(c->Request("POST", "/v1/maps/m/traverses/t1/commit", "", "application/json")->status, 202);
  const std::string done = WaitForStatus(*c, "m", "\"name\":\"t1\"");
  EXPECT_NE(done.find("\"name\":\"t0\""), std::string::npos) << done;
}

// CPU seconds (user + system) the process has used.
double CpuSeconds(pid_t pid) {
  std::istringstream in(Slurp("/proc/" + std::to_string(pid) + "/stat"));
  std::string f;
  double ticks = 0;
  for (int i = 1; i <= 15 && in >> f; ++i) {
    if (i == 14 || i == 15) ticks += std::stod(f);
  }
  return ticks / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// Finding 10: on EMFILE the accept loop retried at once and burned ~90 % of
// a core. Now it backs off, and serves again once descriptors are free.
TEST(DaemonTest, RunningOutOfDescriptorsDoesNotSpinTheAcceptLoop) {
  TempDir d("deltamap_daemon");
  ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(), {}, {"/usr/bin/prlimit", "--nofile=96:96"});
  ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
  std::vector<int> socks;
  for (int i = 0; i < 150; ++i) {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(s.port()));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0)
      socks.push_back(fd);
    else
      close(fd);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const double c0 = CpuSeconds(s.pid());
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const double used = CpuSeconds(s.pid()) - c0;
  EXPECT_LT(used, 0.4) << "the server used " << used << " s of CPU in 2 s while out of descriptors";
  EXPECT_NE(Slurp(s.log_path()).find("accept failed, backing off"), std::string::npos);
  for (int fd : socks) close(fd);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  auto live = Client(s)->Request("GET", "/livez");
  ASSERT_TRUE(live.ok()) << live.status().ToString();
  EXPECT_EQ(live->status, 200);
}

// Finding 10: acknowledged chunks were written without the WAL and lost on
// a server SIGKILL, so a resumed upload started again from frame 0.
TEST(DaemonTest, AcknowledgedChunksSurviveAServerKill) {
  TempDir d("deltamap_daemon");
  const auto frames = deltamap::testing::Gaussian(300, 16, 9);
  {
    ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string());
    ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
    auto c = Client(s);
    ASSERT_EQ(c->Request("PUT", "/v1/maps/m", R"({"dim": 16})", "application/json")->status, 201);
    for (int off = 0; off < 300; off += 100) {
      auto r = c->Request("POST", "/v1/maps/m/traverses/t/chunks?offset=" + std::to_string(off),
                          deltamap::index::EncodeNpy(frames.view().Slice(static_cast<size_t>(off), 100)),
                          "application/x-npy");
      ASSERT_TRUE(r.ok());
      ASSERT_EQ(r->status, 200) << r->body;
    }
    s.Stop(SIGKILL);  // no flush, no close
  }
  ServerProcess again(DELTAMAP_SERVER_BIN, d.root().string());
  ASSERT_GT(again.port(), 0) << Slurp(again.log_path());
  auto st = Client(again)->Request("GET", "/v1/maps/m");
  ASSERT_TRUE(st.ok());
  EXPECT_NE(st->body.find("\"contiguous_frames\":300"), std::string::npos) << st->body;
}

long RssKb(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(f, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  }
  return -1;
}

// Reliability III, finding 1: 64 MiB of a chunk extension with no CRLF, sent
// to GET /livez with no key, grew the server's RSS by about 100 MiB and got no
// answer. It now gets a 400 once the connection's buffer (80 KiB) is full.
TEST(DaemonTest, AHugeChunkExtensionGetsA400AndDoesNotGrowTheServer) {
  TempDir d("deltamap_daemon");
  ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(), {"--admin-key", "a", "--vehicle-key", "v"});
  ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
  const long before = RssKb(s.pid());
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(s.port()));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
  timeval tv{5, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  const std::string head = "GET /livez HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n1;e=";
  ::send(fd, head.data(), head.size(), MSG_NOSIGNAL);
  const std::string piece(1 << 20, 'a');
  size_t sent = 0;
  while (sent < (size_t{64} << 20) && ::send(fd, piece.data(), piece.size(), MSG_NOSIGNAL) > 0) sent += piece.size();
  std::string reply;
  char buf[4096];
  for (ssize_t n; (n = recv(fd, buf, sizeof(buf), 0)) > 0;) reply.append(buf, static_cast<size_t>(n));
  close(fd);
  const long after = RssKb(s.pid());
  EXPECT_EQ(reply.rfind("HTTP/1.1 400", 0), 0u) << reply.substr(0, 300);
  EXPECT_NE(reply.find("a chunk line or trailer exceeds"), std::string::npos) << reply.substr(0, 300);
  EXPECT_LT(sent, size_t{64} << 20) << "the server closed the connection before 64 MiB";
  EXPECT_LT(after - before, 8 * 1024) << "RSS grew from " << before << " to " << after << " kB";
  auto live = Client(s)->Request("GET", "/livez");
  ASSERT_TRUE(live.ok());
  EXPECT_EQ(live->status, 200);
}

// A raw connection to the server that sent one request and waits for its
// answer (so the test can close it early, as a vehicle that gave up).
int SendRaw(int port, const std::string& method, const std::string& target, const std::string& body) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) return -1;
  timeval tv{30, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  const std::string req = method + " " + target + " HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-npy\r\n" +
                          "Content-Length: " + std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body;
  ::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
  return fd;
}

std::string ReadToClose(int fd) {
  std::string out;
  char buf[4096];
  for (ssize_t n; (n = recv(fd, buf, sizeof(buf), 0)) > 0;) out.append(buf, static_cast<size_t>(n));
  close(fd);
  return out;
}

// Reliability III, finding 3: two 9.6 KB batch matches blocked every route,
// /livez included, for their whole run (here about 66 s each on the base
// build); a match whose client had gone ran to its end; SIGTERM waited for
// them past --shutdown-grace. Heavy work now runs on its own pool: probes
// and session batches are answered meanwhile, a match stops when its client
// closes, and the shutdown stops what still runs when the grace is over.
TEST(DaemonTest, HeavyMatchesRunApartAndStopForTheirClientAndTheShutdown) {
  TempDir d("deltamap_daemon");
  ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(), {"--shutdown-grace", "2"});
  ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
  auto c = Client(s);
  ASSERT_EQ(c->Request("PUT", "/v1/maps/m", R"({"dim": 16, "pca_components": 8})", "application/json")->status, 201);
  const auto ref = deltamap::testing::Gaussian(3000, 16, 1);
  ASSERT_EQ(c->Request("PUT", "/v1/maps/m/traverses/ref", deltamap::index::EncodeNpy(ref.view()), "application/x-npy")
                ->status,
            202);
  for (int i = 0; i < 600 && c->Request("GET", "/v1/maps/m")->body.find("\"ready\"") == std::string::npos; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  // The heaviest kind of batch match: 150 frames (9.7 KB), 1000 candidates,
  // Ls 1000 and 16 slopes.
  std::string vel;
  for (int i = 0; i < 16; ++i) vel += (i ? "," : "") + std::to_string(0.25 + 0.25 * i);
  const std::string heavy = "/v1/maps/m/match?seqmatch_length=1000&candidates=1000&velocities=" + vel;
  const std::string q = deltamap::index::EncodeNpy(deltamap::testing::Gaussian(150, 16, 2).view());
  const int a = SendRaw(s.port(), "POST", heavy, q), b = SendRaw(s.port(), "POST", heavy, q);
  ASSERT_GE(a, 0);
  ASSERT_GE(b, 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  for (int i = 0; i < 10; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    auto live = c->Request("GET", "/livez");
    const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(live.ok());
    EXPECT_EQ(live->status, 200);
    EXPECT_LT(took, 1.0) << "/livez waited behind the matches";
  }
  auto opened = c->Request("POST", "/v1/maps/m/sessions", "{}", "application/json");
  ASSERT_EQ(opened->status, 201) << opened->body;
  const size_t at = opened->body.find("\"session_id\":\"") + 14;
  const std::string id = opened->body.substr(at, opened->body.find('"', at) - at);
  const auto t0 = std::chrono::steady_clock::now();
  auto batch = c->Request("POST", "/v1/sessions/" + id + "/frames?seq=0",
                          deltamap::index::EncodeNpy(deltamap::testing::Gaussian(20, 16, 3).view()), "application/x-npy");
  EXPECT_EQ(batch->status, 200) << batch->body << " " << id;
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 2.0)
      << "a session batch waited behind the matches";
  // Both clients give up: their matches stop, and a small one runs at once.
  close(a);
  close(b);
  const auto t1 = std::chrono::steady_clock::now();
  auto small = c->Request("POST", "/v1/maps/m/match?seqmatch_length=1", q, "application/x-npy");
  ASSERT_TRUE(small.ok());
  EXPECT_EQ(small->status, 200) << small->body;
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count(), 10.0)
      << "the abandoned matches ran on";
  // SIGTERM with a match running: it stops at the end of the 2 s grace, is
  // answered 503, and the process exits.
  const int running = SendRaw(s.port(), "POST", heavy, q);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto t2 = std::chrono::steady_clock::now();
  const int status = s.Stop(SIGTERM);
  const double exit_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t2).count();
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  EXPECT_LT(exit_s, 6.0) << "the shutdown waited for the match";
  const std::string answer = ReadToClose(running);
  EXPECT_EQ(answer.rfind("HTTP/1.1 503", 0), 0u) << answer.substr(0, 300);
  EXPECT_NE(answer.find("the server is shutting down"), std::string::npos) << answer.substr(0, 300);
  const std::string log = Slurp(s.log_path());
  size_t stopped = 0;
  for (size_t p = log.find("\"route\":\"/v1/maps/{map}/match\",\"status\":503"); p != std::string::npos;
       p = log.find("\"route\":\"/v1/maps/{map}/match\",\"status\":503", p + 1))
    ++stopped;
  EXPECT_EQ(stopped, 3u) << "the two abandoned matches and the one at shutdown end as 503: " << log;
}

}  // namespace
