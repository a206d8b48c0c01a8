// Crash safety: a child process ingests, commits, deletes a traverse (index
// rebuild) and commits again; the parent SIGKILLs it at 50+ points spread
// over the whole run, reopens the store and checks that every map is exactly
// one of the generations the workload publishes, byte for byte, and serves.
//
// The child is this test binary re-executed (fork + exec, so no OpenMP or
// RocksDB threads are inherited), selected with DELTAMAP_CRASH_DIR.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <thread>

#include "deltamap/base/bytes.h"
#include "store_test_util.h"

namespace deltamap::api {
namespace {

using testing::Pair;
using testing::TempDir;

struct Dataset {
  std::vector<index::Matrix> traverses;  // t0..t3
  Dataset() {
    auto a = Pair(1500, 24, 21), b = Pair(1500, 24, 22);
    traverses = {a.reference, a.query, b.reference, b.query};
  }
};
const Dataset& Data() {
  static const Dataset* d = new Dataset;
  return *d;
}

MapConfig ConfigA() {
  MapConfig c = testing::SmallConfig(24, IndexChoice::kFlann);
  c.pca_components = 12;
  return c;
}

// The workload; `mark` is called before each step with its name. Chunks
// arrive 1 ms apart, as over a network, so an upload spans real time and the
// kills land in it too (a local PutChunk alone takes microseconds).
void Workload(MapStore& s, const std::function<void(const std::string&)>& mark, bool paced = true) {
  auto upload = [&](const std::string& map, int t) {
    const index::Matrix& f = Data().traverses[static_cast<size_t>(t)];
    std::string name(1, 't');
    name += std::to_string(t);
    for (size_t off = 0; off < f.rows(); off += 100) {
      mark("chunk");
      auto r = s.PutChunk(map, name, off, f.view().Slice(off, std::min<size_t>(100, f.rows() - off)));
      if (!r.ok()) std::abort();
      if (paced) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    mark("commit");
    if (!s.Commit(map, name).ok()) std::abort();
  };
  mark("create");
  if (!s.CreateMap("a", ConfigA(), nullptr).ok()) std::abort();
  if (!s.CreateMap("b", testing::SmallConfig(24), nullptr).ok()) std::abort();
  upload("a", 0);
  upload("b", 0);
  upload("a", 1);
  upload("a", 2);
  mark("rebuild");
  if (!s.DeleteTraverse("a", "t1").ok()) std::abort();
  upload("a", 3);
  mark("done");
}

// What a generation looks like: traverse names and a CRC of their vectors.
using State = std::vector<std::pair<std::string, uint32_t>>;

State Observe(const MapSnapshot& snap) {
  State st;
  for (const auto& t : snap.traverses) {
    uint32_t crc = 0;
    if (snap.index) {
      crc = Crc32(snap.index->vectors().row(t.row_offset), t.rows * snap.stored_dim * sizeof(float));
    }
    st.emplace_back(t.name, crc);
  }
  return st;
}

TEST(CrashChild, Run) {
  const char* dir = std::getenv("DELTAMAP_CRASH_DIR");
  if (!dir) GTEST_SKIP() << "only runs as the child of CrashSafetyTest";
  MapStoreOptions o;
  o.path = std::string(dir) + "/db";
  auto s = MapStore::Open(o);
  if (!s.ok()) std::abort();
  std::ofstream marks(std::string(dir) + "/marks", std::ios::app);
  // Each mark: its name and the CLOCK_MONOTONIC time, shared with the parent.
  Workload(**s, [&](const std::string& m) {
    const double now = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    marks << m << " " << std::fixed << now << "\n" << std::flush;
  });
  std::_Exit(0);
}

pid_t SpawnChild(const std::string& dir) {
  const pid_t pid = fork();
  if (pid == 0) {
    setenv("DELTAMAP_CRASH_DIR", dir.c_str(), 1);
    execl("/proc/self/exe", "crash-child", "--gtest_filter=CrashChild.Run", "--gtest_brief=1", nullptr);
    std::_Exit(127);
  }
  return pid;
}

struct Mark {
  std::string name;
  double t;
};
std::vector<Mark> Marks(const std::string& dir) {
  std::ifstream in(dir + "/marks");
  std::vector<Mark> out;
  Mark m;
  while (in >> m.name >> m.t) out.push_back(m);
  return out;
}
double Now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

TEST(CrashSafetyTest, EveryKillLeavesACompleteGeneration) {
  // Reference run in-process: every published state of each map.
  std::map<std::string, std::vector<State>> valid;
  double total_s = 0;
  {
    TempDir ref;
    MapStoreOptions o;
    o.path = ref.path();
    auto s = MapStore::Open(o);
    ASSERT_OK(s.status());
    valid["a"].push_back({});
    valid["b"].push_back({});
    const auto t0 = std::chrono::steady_clock::now();
    Workload(
        **s,
        [&](const std::string& m) {
          if (m != "chunk" && m != "create") {  // after a commit / rebuild: record the states
            for (const char* name : {"a", "b"}) {
              auto snap = (*s)->Snapshot(name);
              if (snap && (valid[name].empty() || Observe(*snap) != valid[name].back()))
                valid[name].push_back(Observe(*snap));
            }
          }
        },
        /*paced=*/false);
    total_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    (void)total_s;
    for (const char* name : {"a", "b"}) {
      auto snap = (*s)->Snapshot(name);
      if (Observe(*snap) != valid[name].back()) valid[name].push_back(Observe(*snap));
    }
  }
  ASSERT_EQ(valid["a"].size(), 6u);  // {}, t0, t0+t1, t0+t1+t2, t0+t2, t0+t2+t3
  ASSERT_EQ(valid["b"].size(), 2u);
  // Calibration: one child runs to completion; its marks give the time line
  // of every step. Kill i then lands inside step i * steps / kKills, at a
  // seeded random point of it, so kills cover chunks, commits and rebuilds
  // rather than only the longest phases.
  std::vector<Mark> timeline;
  {
    TempDir c;
    const double t_fork = Now();
    const pid_t pid = SpawnChild(c.path(""));
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    timeline = Marks(c.path(""));
    for (auto& m : timeline) m.t -= t_fork;
  }
  ASSERT_GT(timeline.size(), 10u);
  ASSERT_EQ(timeline.back().name, "done");
  std::map<std::string, int> killed_in;
  std::map<size_t, int> generations_seen;
  constexpr int kKills = 60;
  std::mt19937 rng(4242);
  // Every step that is not a chunk gets kills of its own (the rebuild three),
  // the rest are spread evenly over the chunk steps.
  std::vector<size_t> targets, chunk_steps;
  for (size_t i = 0; i + 1 < timeline.size(); ++i) {
    if (timeline[i].name == "chunk") {
      chunk_steps.push_back(i);
    } else {
      for (int r = 0; r < (timeline[i].name == "rebuild" ? 3 : 1); ++r) targets.push_back(i);
    }
  }
  ASSERT_LT(targets.size(), static_cast<size_t>(kKills));
  const size_t fill = static_cast<size_t>(kKills) - targets.size();
  for (size_t i = 0; i < fill; ++i) targets.push_back(chunk_steps[i * chunk_steps.size() / fill]);
  for (int i = 0; i < kKills; ++i) {
    TempDir d;
    const std::string dir = d.path("");
    const size_t step = targets[static_cast<size_t>(i)];
    // Wait for the child to reach the target step (its mark), then kill it a
    // random fraction of the step's calibrated length later. Anchoring on the
    // mark, not on the time since fork, keeps the kills on their steps when
    // the machine is busy (ctest -j runs other suites beside this one).
    const double into =
        std::uniform_real_distribution<double>(0.0, 1.0)(rng) * (timeline[step + 1].t - timeline[step].t);
    const pid_t pid = SpawnChild(dir);
    ASSERT_GT(pid, 0);
    int status = 0;
    bool reaped = false;
    for (int polls = 0; polls < 60000 && Marks(dir).size() <= step; ++polls) {
      if (waitpid(pid, &status, WNOHANG) == pid) {  // ended before the step (a crash of its own)
        reaped = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    if (!reaped) {
      std::this_thread::sleep_for(std::chrono::duration<double>(into));
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
    }
    const auto marks = Marks(dir);
    const std::string mark = !WIFSIGNALED(status) ? "finished" : marks.empty() ? "startup" : marks.back().name;
    killed_in[mark]++;
    // Reopen and check every map.
    MapStoreOptions o;
    o.path = dir + "/db";
    auto s = MapStore::Open(o);
    ASSERT_TRUE(s.ok()) << s.status().ToString() << " after kill " << i << " in " << mark;
    for (const auto& st : (*s)->List()) {
      ASSERT_NE(st.state, MapState::kFailed) << st.name << ": " << st.message;
      auto snap = (*s)->Snapshot(st.name);
      State seen;
      if (snap) seen = Observe(*snap);
      const auto& ok = valid[st.name];
      const auto it = std::find(ok.begin(), ok.end(), seen);
      ASSERT_NE(it, ok.end()) << "kill " << i << " (" << mark << "): map " << st.name
                              << " is not a published generation (" << seen.size() << " traverses)";
      if (st.name == "a") generations_seen[static_cast<size_t>(it - ok.begin())]++;
      if (snap) {  // and it serves
        index::Neighbors nn;
        ASSERT_OK(snap->index->Search(snap->index->vectors().Slice(0, 3), 1, &nn));
        EXPECT_EQ(nn.id(0, 0), 0);
      }
    }
    // Recovery leaves the store usable: finish what the child was doing.
    if (auto a = (*s)->GetStatus("a"); a.ok()) {
      for (const auto& [name, staged] : a->staging) ASSERT_OK((*s)->DeleteTraverse("a", name));
    }
  }
  std::string summary;
  for (const auto& [m, n] : killed_in) summary += m + "=" + std::to_string(n) + " ";
  RecordProperty("kills", summary);
  std::cout << "[ kills    ] " << summary << "\n";
  EXPECT_GE(killed_in["chunk"], 1) << summary;
  EXPECT_GE(killed_in["commit"], 1) << summary;
  EXPECT_GE(killed_in["rebuild"], 1) << summary;
  EXPECT_GE(generations_seen.size(), 3u);  // kills landed across several generations
}

}  // namespace
}  // namespace deltamap::api
