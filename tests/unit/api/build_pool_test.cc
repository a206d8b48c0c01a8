#include "deltamap/api/build_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace deltamap::api {
namespace {

// A gate a job waits on until the test opens it.
struct Gate {
  std::mutex mu;
  std::condition_variable cv;
  bool open = false;
  void Wait() {
    std::unique_lock<std::mutex> l(mu);
    cv.wait(l, [&] { return open; });
  }
  void Open() {
    {
      std::lock_guard<std::mutex> l(mu);
      open = true;
    }
    cv.notify_all();
  }
};

void WaitFor(const std::function<bool()>& cond) {
  for (int i = 0; i < 2000 && !cond(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_TRUE(cond());
}

TEST(BuildPoolTest, OneWorkerRunsJobsInOrderAndCountsTheQueuePerMap) {
  Gate gate;
  std::vector<int> order;
  std::mutex order_mu;
  auto note = [&](int i) {
    std::lock_guard<std::mutex> l(order_mu);
    order.push_back(i);
  };
  {
    BuildPool pool(1);
    EXPECT_EQ(pool.Submit("a",
                          [&] {
                            gate.Wait();
                            note(0);
                          }),
              0u);
    WaitFor([&] { return pool.running() == 1; });
    EXPECT_EQ(pool.Submit("b", [&] { note(1); }), 1u);
    EXPECT_EQ(pool.Submit("a", [&] { note(2); }), 2u);
    EXPECT_EQ(pool.queued(), 2u);
    EXPECT_EQ(pool.queued("a"), 1u);
    EXPECT_EQ(pool.pending("a"), 2u);  // one running, one waiting
    EXPECT_EQ(pool.queued("b"), 1u);
    EXPECT_EQ(pool.queued("c"), 0u);
    gate.Open();
  }  // the destructor waits for every queued job
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2}));
}

TEST(BuildPoolTest, BoundedThreadsAndAThrowingJobDoesNotStopThePool) {
  std::atomic<int> at_once{0}, most{0}, done{0};
  {
    BuildPool pool(2);
    for (int i = 0; i < 20; ++i) {
      pool.Submit("m" + std::to_string(i % 4), [&, i] {
        const int now = ++at_once;
        int m = most.load();
        while (now > m && !most.compare_exchange_weak(m, now)) {
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
        --at_once;
        ++done;
        if (i % 5 == 0) throw std::runtime_error("a failing build");
      });
    }
  }
  EXPECT_EQ(done.load(), 20);
  EXPECT_LE(most.load(), 2);
  EXPECT_GE(most.load(), 1);
}

}  // namespace
}  // namespace deltamap::api

namespace deltamap::api {
namespace {

TEST(BuildPoolTest, TwoJobsOfOneMapNeverRunAtOnceButOtherMapsOvertake) {
  Gate gate;
  std::atomic<int> a_running{0}, a_most{0};
  std::atomic<bool> b_ran{false};
  {
    BuildPool pool(2);
    auto a_job = [&] {
      a_most = std::max(a_most.load(), ++a_running);
      gate.Wait();
      --a_running;
    };
    pool.Submit("a", a_job);
    pool.Submit("a", a_job);
    pool.Submit("b", [&] { b_ran = true; });
    WaitFor([&] { return b_ran.load(); });  // the second worker skipped a's queued job
    EXPECT_EQ(pool.queued("a"), 1u);
    EXPECT_EQ(a_running.load(), 1);
    gate.Open();
  }
  EXPECT_EQ(a_most.load(), 1);
}

TEST(BuildPoolTest, WaitIdleReturnsOnceEveryJobHasRun) {
  BuildPool pool(1);
  std::atomic<int> done{0};
  for (int i = 0; i < 5; ++i) {
    pool.Submit("m", [&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      ++done;
    });
  }
  pool.WaitIdle();
  EXPECT_EQ(done.load(), 5);
  EXPECT_EQ(pool.pending("m"), 0u);
  pool.WaitIdle();  // idle already: returns at once
}

}  // namespace
}  // namespace deltamap::api
