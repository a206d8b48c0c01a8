// Map store at scale: chunked ingest of a synthetic D-dimensional traverse
// (default 1M x 4096, k = 128), then, in a separate invocation, open-to-ready
// and the resident memory of the served map.
//
//   bench_store ingest --dir DIR [--n 1000000] [--dim 4096] [--k 128] [--chunk 1000] [--index auto|exact|flann]
//                      [--disk-reserve 268435456]
//   bench_store open --dir DIR
//   bench_store session-recall --dir DIR [--vehicles 16] [--frames 1000] [--noise 0.3] [--sequence filter|seqmatch]
//                              [--compare-dense 1] [--oracle 0]
//                              [--search auto|global|tracking] [--global-every 10] [--track-window 64]
//                              [--global-checks 128] [--search-checks 0]
//
// `ingest` reports upload (PutChunk) and commit time by phase, frames/s over
// upload + descriptors/projection/normalisation + vector writes (the index
// build is reported on its own line), the index's recall@1 against exact
// search on 2000 stored vectors with noise, and peak RSS. Frame generation is
// excluded from every timing. `open` reports open-to-ready seconds and the
// process's resident memory once the map is served. `session-recall` streams
// bench_load's query route (the map's route under another condition) through
// the session pipeline (api::FrameStream) for several vehicles and reports
// the recall@1 of each frame's searched top-1 against an exact search of the
// whole map with the same delta, plus the match accuracy.
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>

#include "bench_common.h"
#include "deltamap/api/map_store.h"
#include "deltamap/api/session.h"
#include "deltamap/index/eval.h"

using namespace deltamap;

namespace {

double RssMb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atof(line.c_str() + 6) / 1024.0;
  }
  return 0;
}

// --disk-reserve BYTES: the free-space accounting deltamapd runs with
// (its default, 256 MiB); 0 turns it off, as the library's default.
std::unique_ptr<api::MapStore> OpenStore(const std::string& dir, uint64_t disk_reserve = 0) {
  api::MapStoreOptions o;
  o.path = dir;
  o.disk_reserve_bytes = disk_reserve;
  auto store = api::MapStore::Open(o);
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", store.status().ToString().c_str());
    return nullptr;
  }
  return std::move(store).value();
}

int Ingest(int argc, char** argv) {
  const std::string dir = bench::Flag(argc, argv, "--dir", "");
  const size_t n = std::stoul(bench::Flag(argc, argv, "--n", "1000000"));
  const size_t dim = std::stoul(bench::Flag(argc, argv, "--dim", "4096"));
  const int k = std::stoi(bench::Flag(argc, argv, "--k", "128"));
  const size_t chunk = std::stoul(bench::Flag(argc, argv, "--chunk", "1000"));
  auto choice = api::ParseIndexChoice(bench::Flag(argc, argv, "--index", "auto"));
  if (dir.empty() || !choice.ok()) {
    std::fprintf(stderr, "usage: bench_store ingest --dir DIR [...]\n");
    return 2;
  }
  auto store = OpenStore(dir, std::stoull(bench::Flag(argc, argv, "--disk-reserve", "268435456")));
  if (!store) return 1;
  api::MapConfig cfg;
  cfg.dim = static_cast<uint32_t>(dim);
  cfg.delta_length = 4;
  cfg.pca_components = k;
  cfg.index = *choice;
  if (auto s = store->CreateMap("bench", cfg, nullptr); !s.ok()) {
    std::fprintf(stderr, "%s\n", s.ToString().c_str());
    return 1;
  }
  std::printf("ingest %zu x %zu frames, k=%d, chunks of %zu, index %s\n", n, dim, k, chunk,
              api::IndexChoiceName(*choice));
  bench::RouteGenerator gen(dim, 99);
  index::Matrix frames;
  double upload = 0;
  for (size_t off = 0; off < n; off += chunk) {
    const size_t rows = std::min(chunk, n - off);
    gen.Next(&frames, rows);
    const double t0 = bench::Now();
    auto r = store->PutChunk("bench", "ref", off, frames.view());
    upload += bench::Now() - t0;
    if (!r.ok()) {
      std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
      return 1;
    }
  }
  frames.Clear();
  std::map<std::string, double> phase_start, phase_secs;
  std::string current;
  double last = bench::Now();
  const double c0 = last;
  auto st = store->Commit("bench", "ref", [&](const std::string& phase_name, double f) {
    const std::string phase = phase_name == "pca" ? (f < 0.5 ? "pca-sample" : "pca-fit") : phase_name;
    if (phase != current) {
      const double now = bench::Now();
      if (!current.empty()) phase_secs[current] += now - last;
      current = phase;
      last = now;
    }
  });
  const double commit = bench::Now() - c0;
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.status().ToString().c_str());
    return 1;
  }
  const double index_build = phase_secs["index"];
  const double ingest = upload + commit - index_build;
  std::printf("upload (PutChunk)        %8.2f s\n", upload);
  for (const auto& [p, s] : phase_secs) std::printf("commit phase %-10s  %8.2f s\n", p.c_str(), s);
  std::printf("commit total             %8.2f s\n", commit);
  std::printf("ingest throughput        %8.0f frames/s  (upload + commit without the index build)\n",
              static_cast<double>(n) / ingest);
  std::printf("index build              %8.2f s  (%s)\n", index_build, st->index_description.c_str());
  // Recall of the served index against exact search.
  auto snap = store->Snapshot("bench");
  const size_t nq = 2000;
  index::Matrix q(nq, snap->stored_dim);
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0.0f, 0.02f);
  for (size_t i = 0; i < nq; ++i) {
    const size_t r = i * (snap->rows() - 1) / (nq - 1);
    for (size_t c = 0; c < q.dim(); ++c) q.at(i, c) = snap->index->vectors().at(r, c) + g(rng);
  }
  index::NormalizeRows(&q);
  auto exact = index::BuildIndex(snap->index->vectors(), index::IndexOptions{});
  index::Neighbors a, e;
  double ts = bench::Now();
  if (!snap->index->Search(q.view(), 1, &a).ok() || !(*exact)->Search(q.view(), 1, &e).ok()) return 1;
  ts = bench::Now() - ts;
  std::printf("recall@1 vs exact        %8.3f  (2000 stored vectors + noise)\n", index::RecallAt1(a, e));
  std::printf("explained variance       %8.3f\n", st->explained_variance);
  std::printf("peak RSS                 %8.0f MB\n", bench::PeakRssMb());
  return 0;
}

int Open(int argc, char** argv) {
  const std::string dir = bench::Flag(argc, argv, "--dir", "");
  const double rss0 = RssMb();
  const double t0 = bench::Now();
  api::MapStoreOptions o;
  o.path = dir;
  auto store = api::MapStore::Open(o);
  const double secs = bench::Now() - t0;
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", store.status().ToString().c_str());
    return 1;
  }
  for (const auto& s : (*store)->List()) {
    std::printf("map %s: %s, %llu frames, k=%u, %s\n", s.name.c_str(), api::MapStateName(s.state),
                static_cast<unsigned long long>(s.frames), s.stored_dim, s.index_description.c_str());
    const double vectors = static_cast<double>(s.frames) * s.stored_dim * 4 / 1048576.0;
    std::printf("open to ready            %8.2f s\n", secs);
    std::printf(
        "resident memory          %8.0f MB (process before open: %.0f MB; N*k*4 = %.0f MB, 1.5*N*k*4 = %.0f MB)\n",
        RssMb(), rss0, vectors, 1.5 * vectors);
  }
  return 0;
}

int SessionRecall(int argc, char** argv) {
  const std::string dir = bench::Flag(argc, argv, "--dir", "");
  const size_t vehicles = std::stoul(bench::Flag(argc, argv, "--vehicles", "16"));
  const size_t frames = std::stoul(bench::Flag(argc, argv, "--frames", "1000"));
  const float noise = std::stof(bench::Flag(argc, argv, "--noise", "0.3"));
  api::SessionOptions so;
  auto mode = api::ParseSearchMode(bench::Flag(argc, argv, "--search", "auto"));
  if (dir.empty() || !mode.ok()) {
    std::fprintf(stderr, "usage: bench_store session-recall --dir DIR [...]\n");
    return 2;
  }
  so.search = *mode;
  so.global_every = std::stoi(bench::Flag(argc, argv, "--global-every", "10"));
  so.track_window = std::stoi(bench::Flag(argc, argv, "--track-window", "64"));
  so.global_checks = std::stoi(bench::Flag(argc, argv, "--global-checks", "128"));
  so.search_checks = std::stoi(bench::Flag(argc, argv, "--search-checks", "0"));
  const std::string sequence = bench::Flag(argc, argv, "--sequence", "");
  if (!sequence.empty()) {
    auto m = api::ParseSequenceMethod(sequence);
    if (!m.ok()) {
      std::fprintf(stderr, "%s\n", m.status().ToString().c_str());
      return 2;
    }
    so.sequence = *m;
  }
  auto store = OpenStore(dir);
  if (!store) return 1;
  auto snap = store->Snapshot("bench");
  if (!snap) {
    std::fprintf(stderr, "no ready map 'bench' in %s\n", dir.c_str());
    return 1;
  }
  const size_t spacing = 37;  // as bench_load
  const index::Matrix route = bench::QueryRoute(snap->config.dim, 99, spacing * vehicles + frames, 1.0f, noise);
  // Halfway through, every vehicle is "kidnapped": its frames continue from
  // another vehicle's place, spacing * vehicles / 2 route frames away (far
  // outside the tracking window), and must relocalise.
  const size_t jump_at = frames / 2;
  auto place = [&](size_t v, size_t f) {
    return f < jump_at ? v * spacing + f : ((v + vehicles / 2) % vehicles) * spacing + f;
  };
  std::vector<double> relocalise;
  index::Matrix queries(vehicles * frames, snap->stored_dim);
  index::Neighbors searched;  // each searched frame's top-1, as the session saw it
  searched.k = 1;
  size_t rows = 0, searched_rows = 0, correct = 0, matched = 0, tracked = 0, confident = 0;
  uint64_t global = 0, local = 0;
  const double t0 = bench::Now();
  // --compare-dense: every vehicle also runs the dense filter (every stored
  // row, K x N state) beside its session; agreement = the same reference
  // frame within +-1 as the dense filter's immediate answer.
  const bool compare = bench::Flag(argc, argv, "--compare-dense", "0") != "0";
  api::SessionOptions dense_opts = so;
  dense_opts.dense_filter_max_rows = UINT64_MAX;
  size_t compared = 0, agreed = 0;
  for (size_t v = 0; v < vehicles; ++v) {
    api::FrameStream fs(snap, so);
    std::unique_ptr<api::FrameStream> dense;
    if (compare) dense = std::make_unique<api::FrameStream>(snap, dense_opts);
    int64_t back_at = -1;
    for (size_t f = 0; f < frames; ++f) {
      const api::FrameAnswer r = fs.Push(route.row(place(v, f)), f);
      if (dense) {
        const api::FrameAnswer d = dense->Push(route.row(place(v, f)), f);
        if (r.has_match && d.has_match) {
          ++compared;
          agreed += r.traverse == d.traverse && std::llabs(r.frame - d.frame) <= 1;
        }
      }
      if (r.centre < 0) continue;
      const int64_t truth = static_cast<int64_t>(place(v, static_cast<size_t>(r.centre)));
      const bool right = r.has_match && std::llabs(r.frame - truth) <= 2;
      if (f >= jump_at && back_at < 0 && right && r.centre >= static_cast<int64_t>(jump_at)) {
        back_at = static_cast<int64_t>(f);
        relocalise.push_back(static_cast<double>(f - jump_at));
      }
      // Search recall only where the frame itself was searched (SeqMatch
      // sessions; the filter searches now and then, or never when dense).
      if (fs.method() == api::SequenceMethod::kSeqMatch) {
        std::copy(fs.last_query().begin(), fs.last_query().end(), queries.row(searched_rows++));
        searched.ids.push_back(fs.last_candidates().ids[0]);
        searched.distances.push_back(fs.last_candidates().distances[0]);
      }
      ++rows;
      tracked += fs.tracking();
      confident += r.confidence >= 0.5f;
      // Accuracy counts the frames whose delta window is all on one side of the jump.
      const bool straddles =
          r.centre + 2 >= static_cast<int64_t>(jump_at) && r.centre < static_cast<int64_t>(jump_at) + 2;
      if (r.has_match && !straddles) {
        ++matched;
        correct += right;
      }
    }
    if (back_at < 0) relocalise.push_back(static_cast<double>(frames - jump_at));
    global += fs.global_searches();
    local += fs.local_searches();
  }
  const double stream_s = bench::Now() - t0;
  index::Neighbors exact;
  // --oracle 0 skips the exact search (profiling); there is nothing to check
  // it against when no frame was searched by itself.
  const bool with_oracle = bench::Flag(argc, argv, "--oracle", "1") != "0" && searched_rows > 0;
  if (with_oracle) {
    auto oracle = index::BuildIndex(snap->index->vectors(), index::IndexOptions{});
    if (!oracle.ok() || !(*oracle)->Search(queries.view().Slice(0, searched_rows), 1, &exact).ok()) return 1;
  }
  searched.queries = searched_rows;
  std::printf("map: %zu vectors, %s; search %s (global every %d, window +-%d)\n", snap->rows(),
              snap->index->Describe().c_str(), api::SearchModeName(so.search), so.global_every, so.track_window);
  std::printf("frames searched          %8zu  (%zu vehicles x %zu frames, %.0f%% of them localised)\n", rows, vehicles,
              frames, 100.0 * static_cast<double>(tracked) / static_cast<double>(rows));
  std::printf("confidence >= 0.5        %8.4f  of searched frames (method %s%s)\n",
              static_cast<double>(confident) / static_cast<double>(std::max<size_t>(rows, 1)),
              api::SequenceMethodName(so.sequence.value_or(snap->config.sequence)),
              so.sequence == api::SequenceMethod::kFilter && snap->rows() > so.dense_filter_max_rows ? ", sparse" : "");
  std::printf("searches                 %8llu global, %llu local windows\n", static_cast<unsigned long long>(global),
              static_cast<unsigned long long>(local));
  // A different id at the same distance (a tie) is not a miss.
  if (with_oracle) {
    std::printf("recall@1 vs exact        %8.4f  (searched top-1 = exact top-1 of the same delta)\n",
                index::RecallAt1(searched, exact));
  }
  std::printf("matches within +-2       %8.4f  (%zu matched)\n",
              matched ? static_cast<double>(correct) / static_cast<double>(matched) : 0.0, matched);
  if (compare) {
    std::printf("agreement with dense     %8.4f  (%zu frames both answered; the dense filter's immediate answer)\n",
                compared ? static_cast<double>(agreed) / static_cast<double>(compared) : 0.0, compared);
  }
  std::sort(relocalise.begin(), relocalise.end());
  std::printf(
      "relocalised after jump   %8.0f frames median, %.0f max (frames after the jump until the match is right)\n",
      bench::Median(relocalise), relocalise.empty() ? 0.0 : relocalise.back());
  std::printf("stream time              %8.3f ms per frame (one thread)\n",
              1e3 * stream_s / static_cast<double>(vehicles * frames));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string cmd = argc > 1 ? argv[1] : "";
  if (cmd == "ingest") return Ingest(argc, argv);
  if (cmd == "open") return Open(argc, argv);
  if (cmd == "session-recall") return SessionRecall(argc, argv);
  std::fprintf(stderr, "usage: bench_store ingest|open|session-recall --dir DIR [...]\n");
  return 2;
}
