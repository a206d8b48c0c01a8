// A map that is building takes no writes and says so at once; a cancelled
// build leaves the previous generation and the staged frames.
#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <future>
#include <mutex>
#include <thread>

#include "deltamap/api/map_store.h"
#include "store_test_util.h"

namespace deltamap::api {
namespace {

using testing::Pair;
using testing::SmallConfig;
using testing::TempDir;
using testing::Upload;
using namespace std::chrono_literals;

// Holds a build at its first "project" progress report until Open().
struct BuildHold {
  std::mutex mu;
  std::condition_variable cv;
  bool reached = false, open = false;
  ProgressFn Fn() {
    return [this](const std::string& phase, double) {
      if (phase != "project") return;
      std::unique_lock<std::mutex> l(mu);
      reached = true;
      cv.notify_all();
      cv.wait(l, [&] { return open; });
    };
  }
  void WaitReached() {
    std::unique_lock<std::mutex> l(mu);
    ASSERT_TRUE(cv.wait_for(l, 30s, [&] { return reached; }));
  }
  void Open() {
    std::lock_guard<std::mutex> l(mu);
    open = true;
    cv.notify_all();
  }
};

std::unique_ptr<MapStore> OpenAt(const std::string& path) {
  MapStoreOptions o;
  o.path = path;
  auto s = MapStore::Open(o);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::move(s).value() : nullptr;
}

// Runs `write` on another thread and returns its status, failing the test if
// it does not answer within two seconds (it used to wait for the build).
Status AnswersAtOnce(const std::function<Status()>& write) {
  auto f = std::async(std::launch::async, write);
  if (f.wait_for(2s) != std::future_status::ready) {
    ADD_FAILURE() << "a write to a building map waited for the build";
    f.wait();
  }
  return f.get();
}

TEST(BuildClaimTest, WritesToABuildingMapAnswerFailedPreconditionAtOnce) {
  TempDir d;
  auto s = OpenAt(d.path());
  auto pair = Pair(400, 32, 3);
  ASSERT_OK(s->CreateMap("m", SmallConfig(32), nullptr));
  ASSERT_OK(Upload(*s, "m", "ref", pair.reference, 100));
  ASSERT_OK(Upload(*s, "m", "second", pair.query, 100, /*commit=*/false));
  BuildHold hold;
  auto build = std::async(std::launch::async, [&] { return s->Commit("m", "second", hold.Fn()).status(); });
  hold.WaitReached();

  const index::Matrix more = Pair(50, 32, 4).reference;
  for (const auto& [what, write] : std::vector<std::pair<std::string, std::function<Status()>>>{
           {"chunk", [&] { return s->PutChunk("m", "third", 0, more.view()).status(); }},
           {"commit", [&] { return s->Commit("m", "second").status(); }},
           {"traverse deletion", [&] { return s->DeleteTraverse("m", "ref"); }},
           {"positions", [&] { return s->PutPositions("m", "ref", std::vector<double>(2 * 400, 0.0)); }},
           {"map deletion", [&] { return s->DeleteMap("m"); }},
       }) {
    const Status st = AnswersAtOnce(write);
    EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition) << what << ": " << st.ToString();
    EXPECT_NE(st.message().find("is building"), std::string::npos) << what << ": " << st.message();
  }
  // Reads go on, from the generation being replaced.
  auto status = s->GetStatus("m");
  ASSERT_OK(status.status());
  EXPECT_EQ(status->state, MapState::kBuilding);
  ASSERT_NE(s->Snapshot("m"), nullptr);
  EXPECT_EQ(s->Snapshot("m")->traverses.size(), 1u);

  hold.Open();
  ASSERT_OK(build.get());
  EXPECT_EQ(s->Snapshot("m")->traverses.size(), 2u);
  EXPECT_OK(s->PutChunk("m", "third", 0, more.view()).status());  // writable again
}

TEST(BuildClaimTest, ACancelledBuildKeepsTheLastGenerationAndTheStagedFrames) {
  TempDir d;
  auto pair = Pair(400, 32, 5);
  uint64_t generation = 0;
  {
    auto s = OpenAt(d.path());
    ASSERT_OK(s->CreateMap("m", SmallConfig(32), nullptr));
    ASSERT_OK(Upload(*s, "m", "ref", pair.reference, 100));
    ASSERT_OK(Upload(*s, "m", "second", pair.query, 100, /*commit=*/false));
    generation = s->GetStatus("m")->generation;
    BuildHold hold;
    auto build = std::async(std::launch::async, [&] { return s->Commit("m", "second", hold.Fn()).status(); });
    hold.WaitReached();
    s->CancelBuilds();
    hold.Open();
    const Status st = build.get();
    EXPECT_EQ(st.code(), StatusCode::kUnavailable) << st.ToString();
    auto status = s->GetStatus("m");
    EXPECT_EQ(status->state, MapState::kReady);
    EXPECT_EQ(status->generation, generation);
    EXPECT_NE(status->message.find("cancelled"), std::string::npos) << status->message;
    ASSERT_EQ(status->staging.size(), 1u);
    EXPECT_EQ(status->staging[0].first, "second");
    // A later build stops before it starts.
    EXPECT_EQ(s->Commit("m", "second").status().code(), StatusCode::kUnavailable);
  }
  auto s = OpenAt(d.path());  // after a restart the commit can simply be repeated
  EXPECT_EQ(s->GetStatus("m")->generation, generation);
  ASSERT_OK(s->Commit("m", "second").status());
  EXPECT_EQ(s->Snapshot("m")->traverses.size(), 2u);
}

}  // namespace
}  // namespace deltamap::api
