// The server-level crash test: the real deltamapd is SIGKILLed 50 times at
// random moments while a client uploads chunks, commits (builds), opens
// sessions and posts frames. After every restart each committed map answers
// a fixed batch match byte for byte as it did at that generation before, and
// every chunk that was acknowledged is still staged (or committed).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>

#include "../testing/server_process.h"
#include "../testing/temp_dir.h"
#include "../testing/test_util.h"
#include "deltamap/api/wire.h"
#include "deltamap/clients/http_client.h"
#include "deltamap/index/npy.h"

namespace {

using deltamap::testing::ServerProcess;
using deltamap::testing::TempDir;
namespace dc = deltamap::clients;
namespace wire = deltamap::api::wire;

std::string Slurp(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return "";
  std::string out;
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof(buf), f)) > 0;) out.append(buf, n);
  std::fclose(f);
  return out;
}

constexpr int kKills = 50;
constexpr size_t kFrames = 2000, kChunk = 250, kDim = 32;

struct Ledger {
  std::mutex mu;
  std::map<std::string, size_t> acked;  // "map/traverse" -> frames acknowledged from offset 0
  std::string phase = "start";          // what the client was doing last
};

// Uploads, commits, then runs sessions until the server dies.
void Drive(const std::string& url, int round, Ledger* ledger) {
  auto c = dc::HttpClient::Create(url, "");
  if (!c.ok()) return;
  const std::string map = round % 2 ? "a" : "b", trav = "t" + std::to_string(round);
  const auto frames = deltamap::testing::Gaussian(kFrames, kDim, 100 + static_cast<uint64_t>(round));
  auto set_phase = [&](const char* p) {
    std::lock_guard<std::mutex> l(ledger->mu);
    ledger->phase = p;
  };
  set_phase("upload");
  for (size_t off = 0; off < kFrames; off += kChunk) {
    auto r = (*c)->Request("POST", "/v1/maps/" + map + "/traverses/" + trav + "/chunks?offset=" + std::to_string(off),
                           deltamap::index::EncodeNpy(frames.view().Slice(off, kChunk)), "application/x-npy");
    if (!r.ok() || r->status != 200) return;
    std::lock_guard<std::mutex> l(ledger->mu);
    ledger->acked[map + "/" + trav] = off + kChunk;
  }
  set_phase("commit");
  auto r = (*c)->Request("POST", "/v1/maps/" + map + "/traverses/" + trav + "/commit", "", "application/json");
  if (!r.ok()) return;
  set_phase("build");
  for (int i = 0; i < 200; ++i) {  // until the build is over
    auto st = (*c)->Request("GET", "/v1/maps/" + map);
    if (!st.ok()) return;
    if (st->body.find("\"state\":\"building\"") == std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  set_phase("sessions");
  const auto q = deltamap::testing::Gaussian(20, kDim, 7);
  for (int s = 0; s < 1000; ++s) {
    auto open = (*c)->Request("POST", "/v1/maps/" + map + "/sessions", "{}", "application/json");
    if (!open.ok() || open->status != 201) return;
    auto info = wire::DecodeSessionOpened(open->body);
    if (!info.ok()) return;
    for (int b = 0; b < 5; ++b) {
      auto f =
          (*c)->Request("POST", "/v1/sessions/" + info->id + "/frames?seq=" + std::to_string(4 * b),
                        deltamap::index::EncodeNpy(q.view().Slice(static_cast<size_t>(b) * 4, 4)), "application/x-npy");
      if (!f.ok()) return;
      ASSERT_EQ(f->status, 200) << f->body;  // a live server answers every batch
    }
    (void)(*c)->Request("DELETE", "/v1/sessions/" + info->id);
  }
}

TEST(KillTest, FiftyKillsLoseNoCommittedAnswerAndNoAcknowledgedChunk) {
  TempDir d("deltamap_kill");
  const std::string query = deltamap::index::EncodeNpy(deltamap::testing::Gaussian(30, kDim, 5).view());
  std::map<std::string, std::string> answers;  // "map@generation" -> match body
  std::map<std::string, int> kills_by_phase;
  Ledger ledger;
  std::mt19937 rng(2026);
  size_t compared = 0;
  for (int round = 0; round <= kKills; ++round) {
    ServerProcess s(DELTAMAP_SERVER_BIN, d.root().string());
    ASSERT_GT(s.port(), 0) << "round " << round << "\n" << Slurp(s.log_path());
    auto c = std::move(dc::HttpClient::Create(s.url(), "")).value();
    if (round == 0) {
      const std::string cfg = R"({"dim": 32, "delta_length": 4, "pca_components": 8})";
      ASSERT_EQ(c->Request("PUT", "/v1/maps/a", cfg, "application/json")->status, 201);
      ASSERT_EQ(c->Request("PUT", "/v1/maps/b", cfg, "application/json")->status, 201);
    }
    for (const std::string map : {"a", "b"}) {
      auto st = c->Request("GET", "/v1/maps/" + map);
      ASSERT_TRUE(st.ok() && st->status == 200) << "round " << round;
      auto status = wire::DecodeMapStatus(st->body);
      ASSERT_TRUE(status.ok()) << st->body;
      std::lock_guard<std::mutex> l(ledger.mu);
      for (const auto& [key, n] : ledger.acked) {  // every acknowledged chunk survived
        if (key.rfind(map + "/", 0) != 0) continue;
        const std::string trav = key.substr(2);
        bool committed = false, staged = false;
        for (const auto& t : status->traverses) committed |= t.name == trav;
        for (const auto& [name, frames] : status->staging) staged |= name == trav && frames >= n;
        EXPECT_TRUE(committed || staged) << "round " << round << ": " << key << " had " << n
                                         << " frames acknowledged: " << st->body;
      }
      if (status->state != deltamap::api::MapState::kReady) continue;
      auto m = c->Request("POST", "/v1/maps/" + map + "/match", query, "application/x-npy");
      ASSERT_TRUE(m.ok() && m->status == 200) << (m.ok() ? m->body : m.status().ToString());
      const std::string key = map + "@" + std::to_string(status->generation);
      auto [it, fresh] = answers.emplace(key, m->body);
      if (!fresh) {
        EXPECT_EQ(m->body, it->second) << "round " << round << ": " << key << " answers differently";
        ++compared;
      }
    }
    if (round == kKills) break;
    // Staged traverses of rounds whose commit never started are committed on
    // a later round's map too: leave them, they stay staged (checked above).
    // Kill points rotate: during the upload, around the commit and its
    // build, and during session traffic, each at a random moment.
    {
      std::lock_guard<std::mutex> l(ledger.mu);
      ledger.phase = "start";
    }
    std::thread driver(Drive, s.url(), round, &ledger);
    const std::string target = round % 3 == 0 ? "upload" : round % 3 == 1 ? "commit" : "sessions";
    for (int i = 0; i < 5000; ++i) {
      {
        std::lock_guard<std::mutex> l(ledger.mu);
        if (ledger.phase == target || (target == "commit" && ledger.phase == "build")) break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    const int window_ms = target == "upload" ? 20 : target == "commit" ? 15 : 300;
    std::this_thread::sleep_for(std::chrono::milliseconds(std::uniform_int_distribution<int>(0, window_ms)(rng)));
    {
      std::lock_guard<std::mutex> l(ledger.mu);
      ++kills_by_phase[ledger.phase];
    }
    const int ws = s.Stop(SIGKILL);
    EXPECT_TRUE(WIFSIGNALED(ws) && WTERMSIG(ws) == SIGKILL) << "round " << round << ": the server had already died";
    driver.join();
  }
  std::string phases;
  for (const auto& [p, n] : kills_by_phase) phases += " " + p + "=" + std::to_string(n);
  std::printf("%d kills:%s; %zu answers compared byte for byte, %zu generations seen\n", kKills, phases.c_str(),
              compared, answers.size());
  EXPECT_GT(compared, 20u);
}

}  // namespace
