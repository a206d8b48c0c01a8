// Offline subcommands of the `deltamap` CLI. They link index/ directly and
// read and write local files; nothing here talks HTTP. Each returns a Status
// whose message is the one line the CLI prints on failure.
#pragma once

#include <cstdint>
#include <cstdio>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/eval.h"
#include "deltamap/index/matrix.h"
#include "deltamap/index/nn_index.h"
#include "deltamap/index/npy.h"
#include "deltamap/index/seq_filter.h"
#include "deltamap/index/seqmatch.h"

namespace deltamap::clients {

// Whole-file helpers.
Result<std::string> ReadFile(const std::string& path);
Status WriteFile(const std::string& path, const std::string& bytes);
// Creates a directory and its parents if they do not exist.
Status MakeDirs(const std::string& dir);
Result<index::Matrix> ReadNpyFile(const std::string& path);
// Rows [start, start + count) of a 2-D .npy file (fewer at its end) into a
// new .npy of the same dtype, read without loading the file; *written gets
// the number of rows. Errors: an unreadable or malformed file, start past
// the last row, count 0.
Status SliceNpy(const std::string& in, uint64_t start, uint64_t count, const std::string& out, uint64_t* written);

// Streams the rows of a 2-D .npy file in chunks without loading it whole.
class NpyRowReader {
 public:
  static Result<std::unique_ptr<NpyRowReader>> Open(const std::string& path);
  ~NpyRowReader();
  uint64_t rows() const { return h_.shape[0]; }
  uint64_t dim() const { return h_.shape[1]; }
  const index::NpyHeader& header() const { return h_; }
  // The next n rows, converted to float32.
  Status Next(size_t n, index::Matrix* out);
  // The next n rows as the file's raw bytes (dtype header().descr).
  Status NextRaw(size_t n, std::string* out);
  // Positions the reader at row r.
  Status Seek(uint64_t r);

 private:
  NpyRowReader() = default;
  std::FILE* f_ = nullptr;
  index::NpyHeader h_;
  std::string buf_;
};

inline index::SeqMatchOptions SingleFrame() {
  index::SeqMatchOptions s;
  s.length = 1;
  return s;
}

struct MatchOptions {
  index::DescriptorOptions descriptor;              // op, L, mode
  int pca_components = 0;                           // 0 = no PCA
  double whiten = 0;                                // PCA shrinkage whitening a (0 = off; the server's "whiten" is 3)
  index::SeqMatchOptions seqmatch = SingleFrame();  // length 1 = no SeqMatch
  index::IndexOptions index;
  int candidates = 10;  // top-K per frame for candidate SeqMatch / recall@K
  enum class SeqMode { kAuto, kFull, kCandidates } seq_mode = SeqMode::kAuto;
  // kFilter: the velocity-state filter (index/seq_filter.h) on the full
  // distance matrix instead of SeqMatch; a row's distance is then
  // 1 - confidence, so thresholds and PR curves order by confidence.
  enum class Sequence { kSeqMatch, kFilter } sequence = Sequence::kSeqMatch;
  index::FilterOptions filter;
  // The filter on a sparse support (index/sparse_filter.h), seeded every
  // frame by the query's top `candidates` from the index; lag 0.
  bool sparse = false;
  bool verbose = false;
};

struct MatchRow {
  int64_t query = 0;
  int64_t match = -1;
  double distance = 0;  // sequence score (or single-frame distance)
  double single_frame_distance = 0;
  double ratio = 1;
  std::vector<int64_t> ranked;
};

struct MatchReport {
  std::vector<MatchRow> rows;  // one per query frame, in frame order
  std::string index_description;
  double explained_variance = 0;  // with PCA
  double seconds_descriptors = 0, seconds_pca = 0, seconds_search = 0, seconds_seqmatch = 0;
};

// The whole offline pipeline on in-memory traverses. Takes the raw frames by
// value and frees each side as soon as its descriptors exist, to bound peak memory.
Result<MatchReport> MatchTraverses(index::Matrix ref, index::Matrix qry, const MatchOptions& opts);

// CSV: query,match,distance,single_frame_distance,ratio,ranked (ranked is ';'-separated).
std::string MatchesToCsv(const std::vector<MatchRow>& rows);
Result<std::vector<index::MatchRecord>> ParseMatchesCsv(const std::string& text, bool threshold_by_ratio);

struct EvalOptions {
  std::vector<double> radii = {1, 5, 10, 20};
  std::vector<size_t> recall_k = {1, 5, 10};
  std::string ref_positions, query_positions;  // .npy N x 2; empty = frame identity
  bool threshold_by_ratio = false;
  std::string pr_csv, pr_svg;  // outputs (empty = skip)
  bool json = false;
  // stress.json of `deltamap synth resample`: adds, at the first radius, the
  // recovery after each jump (kidnap) and the stopped frames answered at
  // the true place or not accepted (stops). Text output only.
  std::string stress;
};
Status RunEval(const std::string& matches_csv, const EvalOptions& opts, std::ostream& out);
// Frame identity when both paths are empty, else positions from two N x 2
// .npy files (reference, query); one without the other is kInvalidArgument.
Result<index::GroundTruth> LoadGroundTruth(const std::string& ref_positions, const std::string& query_positions);
// The same on records already parsed (e.g. from saved server answers).
Status RunEvalRecords(const std::vector<index::MatchRecord>& recs, const EvalOptions& opts, std::ostream& out);

// SVG line chart of one or more PR curves (recall on x, precision on y).
struct PrSeries {
  std::string label;
  std::vector<index::PrPoint> points;
};
std::string PrCurvesSvg(const std::vector<PrSeries>& series, const std::string& title);

}  // namespace deltamap::clients
