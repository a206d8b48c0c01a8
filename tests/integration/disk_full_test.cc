// The real deltamapd on a small tmpfs as its --data-dir, filled to the
// reserve and then to the last byte: every write route answers 507 naming
// what to free, the process stays up, reads and sessions go on, a map can
// be deleted, a restart on the full disk serves read-only, and writes come
// back by themselves when space returns, with nothing committed lost.
// Mounting a tmpfs needs root (CI runs as root); elsewhere the test fails
// saying so rather than passing without its disk.
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "../testing/server_process.h"
#include "../testing/temp_dir.h"
#include "../testing/test_util.h"
#include "deltamap/clients/http_client.h"
#include "deltamap/index/npy.h"

namespace {

namespace dc = deltamap::clients;
using deltamap::testing::ServerProcess;
using deltamap::testing::TempDir;

constexpr uint64_t kMiB = 1 << 20;

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

class Tmpfs {
 public:
  Tmpfs(const std::string& path, uint64_t mib) : path_(path) {
    mkdir(path.c_str(), 0755);
    const std::string opt = "size=" + std::to_string(mib) + "m";
    mounted_ = mount("tmpfs", path.c_str(), "tmpfs", 0, opt.c_str()) == 0;
    if (!mounted_) error_ = std::strerror(errno);
  }
  ~Tmpfs() {
    if (mounted_) umount2(path_.c_str(), MNT_DETACH);
  }
  bool mounted() const { return mounted_; }
  const std::string& error() const { return error_; }
  uint64_t free_bytes() const {
    struct statvfs fs {};
    statvfs(path_.c_str(), &fs);
    return static_cast<uint64_t>(fs.f_bavail) * fs.f_frsize;
  }
  // Grows the filler file until `leave` bytes are free (0: until ENOSPC).
  void FillTo(uint64_t leave) {
    std::FILE* f = std::fopen((path_ + "/filler").c_str(), "ab");
    const std::string block(64 * 1024, 'f');
    while (free_bytes() > leave) {
      const size_t n = static_cast<size_t>(std::min<uint64_t>(block.size(), free_bytes() - leave));
      if (std::fwrite(block.data(), 1, n ? n : 1, f) == 0 || std::fflush(f) != 0) break;
    }
    std::fclose(f);
  }
  void Unfill() { std::remove((path_ + "/filler").c_str()); }

 private:
  std::string path_, error_;
  bool mounted_ = false;
};

std::unique_ptr<dc::HttpClient> Client(const ServerProcess& s) {
  auto c = dc::HttpClient::Create(s.url(), "");
  EXPECT_TRUE(c.ok());
  return std::move(c).value();
}

int Status(dc::HttpClient& c, const std::string& method, const std::string& target, const std::string& body = "",
           const std::string& type = "application/json", std::string* reply = nullptr) {
  auto r = c.Request(method, target, body, type);
  if (!r.ok()) return -1;
  if (reply) *reply = r->body;
  return r->status;
}

void WaitReady(dc::HttpClient& c, const std::string& map) {
  for (int i = 0; i < 600; ++i) {
    auto r = c.Request("GET", "/v1/maps/" + map);
    if (r.ok() && r->body.find("\"state\":\"ready\"") != std::string::npos) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ADD_FAILURE() << map << " never became ready";
}

std::string Npy(size_t rows, uint64_t seed) {
  return deltamap::index::EncodeNpy(deltamap::testing::Gaussian(rows, 16, seed).view());
}

// Opens a session on `map` and sends it 20 frames: the status of the batch.
int SessionBatch(dc::HttpClient& c, const std::string& map) {
  std::string body;
  if (Status(c, "POST", "/v1/maps/" + map + "/sessions", "{}", "application/json", &body) != 201) return -1;
  const size_t at = body.find("\"session_id\":\"") + 14;
  const std::string id = body.substr(at, body.find('"', at) - at);
  return Status(c, "POST", "/v1/sessions/" + id + "/frames?seq=0", Npy(20, 7), "application/x-npy");
}

std::string FramesOf(dc::HttpClient& c, const std::string& map) {
  std::string body;
  Status(c, "GET", "/v1/maps/" + map, "", "", &body);
  const size_t at = body.find("\"frames\":");
  return at == std::string::npos ? "" : body.substr(at, body.find(',', at) - at);
}

// Every write route at the full mark: 507 saying "disk full" and what to free.
void ExpectWritesRefused(dc::HttpClient& c, const char* when) {
  SCOPED_TRACE(when);
  std::string body;
  EXPECT_EQ(Status(c, "PUT", "/v1/maps/fresh", R"({"dim": 16, "pca_components": 8})", "application/json", &body), 507)
      << body;
  EXPECT_NE(body.find("disk full: creating map 'fresh'"), std::string::npos) << body;
  EXPECT_NE(body.find("DELETE /v1/maps/{map}"), std::string::npos) << body;
  EXPECT_EQ(Status(c, "POST", "/v1/maps/keep/traverses/more/chunks?offset=0", Npy(500, 3), "application/x-npy", &body),
            507)
      << body;
  EXPECT_EQ(Status(c, "PUT", "/v1/maps/keep/traverses/whole", Npy(500, 3), "application/x-npy", &body), 507) << body;
  EXPECT_EQ(Status(c, "POST", "/v1/maps/keep/traverses/staged/commit", "", "", &body), 507) << body;
  EXPECT_NE(body.find("committing traverse 'staged'"), std::string::npos) << body;
  std::string xy;
  for (int i = 0; i < 2000; ++i) xy += std::string(i ? "," : "") + "[" + std::to_string(i) + ",0]";
  EXPECT_EQ(Status(c, "PUT", "/v1/maps/keep/traverses/ref/positions", R"({"positions": [)" + xy + "]}",
                   "application/json", &body),
            507)
      << body;
  EXPECT_EQ(Status(c, "DELETE", "/v1/maps/keep/traverses/ref", "", "", &body), 507) << body;
  EXPECT_NE(body.find("rebuilding map 'keep'"), std::string::npos) << body;
}

// Reliability III, finding 2: the first write to reach RocksDB on a full
// disk aborted the process (Debian's RocksDB assertion), and a restart on
// the still-full disk aborted again.
TEST(DaemonDiskFullTest, AFullDiskIsAnAnswerNotAnAbort) {
  TempDir d("deltamap_diskfull");
  const std::string mnt = d.root().string() + "/mnt";
  Tmpfs fs(mnt, 256);
  ASSERT_TRUE(fs.mounted()) << "mounting a 256 MiB tmpfs at " << mnt << " failed (" << fs.error()
                            << "): this test needs root, as CI has";
  const std::vector<std::string> flags = {"--data-dir", mnt + "/data", "--disk-reserve", std::to_string(32 * kMiB)};
  std::string keep_frames;
  {
    ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(), flags);
    ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
    auto c = Client(s);
    for (const char* m : {"keep", "drop"}) {
      ASSERT_EQ(Status(*c, "PUT", std::string("/v1/maps/") + m, R"({"dim": 16, "pca_components": 8})"), 201);
      std::string body;
      ASSERT_EQ(Status(*c, "PUT", std::string("/v1/maps/") + m + "/traverses/ref", Npy(2000, 1), "application/x-npy",
                       &body),
                202)
          << body << " (free: " << fs.free_bytes() << ")";
      WaitReady(*c, m);
    }
    ASSERT_EQ(Status(*c, "POST", "/v1/maps/keep/traverses/staged/chunks?offset=0", Npy(300, 2), "application/x-npy"),
              200);
    keep_frames = FramesOf(*c, "keep");
    ASSERT_EQ(keep_frames, "\"frames\":1997");  // 2000 frames, less L - 1 = 3 without a delta

    fs.FillTo(24 * kMiB);  // below the 32 MiB reserve
    ExpectWritesRefused(*c, "below the reserve");
    EXPECT_EQ(Status(*c, "GET", "/livez"), 200);
    EXPECT_EQ(SessionBatch(*c, "keep"), 200) << "sessions go on";

    fs.FillTo(0);  // the last byte
    ExpectWritesRefused(*c, "at the last byte");
    EXPECT_EQ(Status(*c, "GET", "/livez"), 200);
    EXPECT_EQ(SessionBatch(*c, "keep"), 200);
    std::string metrics;
    for (int i = 0; i < 30 && metrics.find("\ndeltamap_writes_admitted 0\n") == std::string::npos; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));  // housekeeping looks once a second
      Status(*c, "GET", "/metrics", "", "", &metrics);
    }
    EXPECT_NE(metrics.find("\ndeltamap_writes_admitted 0\n"), std::string::npos);
    const int st = s.Stop(SIGTERM);
    EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << "exit status " << st << "\n" << Slurp(s.log_path());
  }
  // A restart on the full disk (RocksDB gave back its WAL's preallocated
  // tail at close: take that too): the reserve file is released so RocksDB
  // can open, and the node serves read-only.
  fs.FillTo(0);
  ServerProcess again(DELTAMAP_SERVER_BIN, d.root().string(), flags);
  ASSERT_GT(again.port(), 0) << "no start on a full disk:\n" << Slurp(again.log_path());
  EXPECT_NE(Slurp(again.log_path()).find("disk_full_at_start"), std::string::npos) << Slurp(again.log_path());
  auto c = Client(again);
  EXPECT_EQ(FramesOf(*c, "keep"), keep_frames) << "nothing committed was lost";
  EXPECT_EQ(SessionBatch(*c, "keep"), 200) << "read-only still serves sessions";
  ExpectWritesRefused(*c, "after a restart on the full disk");
  EXPECT_EQ(Status(*c, "DELETE", "/v1/maps/drop"), 200) << "a deletion works on the full disk";
  EXPECT_EQ(Status(*c, "GET", "/v1/maps/drop"), 404);
  fs.FillTo(0);  // what the deletion freed, taken again
  ExpectWritesRefused(*c, "after the deletion's space was taken again");
  EXPECT_EQ(Status(*c, "GET", "/livez"), 200);

  fs.Unfill();  // space returns: writes resume by themselves
  EXPECT_EQ(Status(*c, "PUT", "/v1/maps/fresh", R"({"dim": 16, "pca_components": 8})"), 201);
  EXPECT_EQ(Status(*c, "POST", "/v1/maps/keep/traverses/staged/commit"), 202);
  WaitReady(*c, "keep");
  EXPECT_EQ(FramesOf(*c, "keep"), "\"frames\":2294");  // and 300 - 3 more
  EXPECT_EQ(SessionBatch(*c, "keep"), 200);
  std::string metrics;
  for (int i = 0; i < 30 && metrics.find("\ndeltamap_writes_admitted 1\n") == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    Status(*c, "GET", "/metrics", "", "", &metrics);
  }
  EXPECT_NE(metrics.find("\ndeltamap_writes_admitted 1\n"), std::string::npos);
  const std::string ballast = "\ndeltamap_data_dir_bytes{kind=\"ballast\"} ";
  const size_t b = metrics.find(ballast);
  ASSERT_NE(b, std::string::npos);
  EXPECT_EQ(std::atof(metrics.c_str() + b + ballast.size()), 16777216.0) << "the reserve file is made again: "
                                                             << metrics.substr(b, 60);
  EXPECT_EQ(again.Stop(SIGTERM), 0);
}

// With the disk full and no reserve file left to give back, RocksDB could
// not open its databases: the start says what to free and exits 2 instead
// of aborting, and starts once space is back.
TEST(DaemonDiskFullTest, AStartWithNoRoomAndNoReserveSaysWhatToFree) {
  TempDir d("deltamap_diskfull");
  const std::string mnt = d.root().string() + "/mnt";
  Tmpfs fs(mnt, 256);
  ASSERT_TRUE(fs.mounted()) << "mounting a tmpfs at " << mnt << " failed (" << fs.error() << "): this test needs root";
  const std::vector<std::string> flags = {"--data-dir", mnt + "/data", "--disk-reserve", std::to_string(32 * kMiB)};
  {
    ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(), flags);
    ASSERT_GT(s.port(), 0) << Slurp(s.log_path());
    EXPECT_EQ(s.Stop(SIGTERM), 0);
  }
  ASSERT_EQ(std::remove((mnt + "/data/.deltamap-reserve").c_str()), 0) << "the first start made the reserve file";
  fs.FillTo(0);
  {
    ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string(), flags);
    EXPECT_EQ(s.port(), 0) << "it served on a disk with no room:\n" << Slurp(s.log_path());
    const int st = s.Stop(SIGTERM);
    EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 2) << "wait status " << st << "\n" << Slurp(s.log_path());
    EXPECT_NE(Slurp(s.log_path()).find("free at least 8 MiB"), std::string::npos) << Slurp(s.log_path());
  }
  fs.Unfill();
  ServerProcess again(DELTAMAP_SERVER_BIN, d.root().string(), flags);
  ASSERT_GT(again.port(), 0) << Slurp(again.log_path());
  EXPECT_EQ(again.Stop(SIGTERM), 0);
}

}  // namespace
