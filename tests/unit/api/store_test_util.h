// Helpers for map store tests: traverse upload, small configs, synthetic pairs.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "../../testing/temp_dir.h"
#include "../../testing/test_util.h"
#include "deltamap/api/map_store.h"
#include "deltamap/index/synthetic.h"

namespace deltamap::api::testing {

using deltamap::testing::TempDir;

// Uploads frames in chunks of `chunk` rows and commits.
inline Status Upload(MapStore& s, const std::string& map, const std::string& trav, const index::Matrix& frames,
                     size_t chunk, bool commit = true) {
  for (size_t off = 0; off < frames.rows(); off += chunk) {
    const size_t n = std::min(chunk, frames.rows() - off);
    auto r = s.PutChunk(map, trav, off, frames.view().Slice(off, n));
    if (!r.ok()) return r.status();
  }
  if (!commit) return Status::Ok();
  return s.Commit(map, trav).status();
}

// A store on `path` with default options; its events ("event map detail")
// are appended to *events when given. Null (and a test failure) on error.
inline std::unique_ptr<MapStore> OpenStore(const std::string& path, std::vector<std::string>* events = nullptr) {
  MapStoreOptions o;
  o.path = path;
  if (events) {
    o.log = [events](const std::string& ev, const std::string& map, const std::string& detail) {
      events->push_back(ev + " " + map + " " + detail);
    };
  }
  auto s = MapStore::Open(o);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::move(s).value() : nullptr;
}

// The directory of map `id`'s own database under a store's root.
inline std::string MapDbPath(const std::string& root, uint32_t id) { return root + "/maps/" + std::to_string(id); }

inline MapConfig SmallConfig(uint32_t dim, IndexChoice idx = IndexChoice::kExact) {
  MapConfig c;
  c.dim = dim;
  c.delta_length = 8;
  c.pca_components = 16;
  c.index = idx;
  return c;
}

inline index::SyntheticPair Pair(size_t frames, size_t dim, uint64_t seed) {
  index::SyntheticOptions o;
  o.reference_frames = frames;
  o.dim = dim;
  o.seed = seed;
  return index::MakeSyntheticPair(o);
}

}  // namespace deltamap::api::testing
