#include "candidate_search.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>


namespace deltamap::api {

int SearchChecks(const MapSnapshot& map, const SessionOptions& opts) {
  if (opts.search_checks > 0 || map.index_options.checks > 0) return opts.search_checks;  // 0: the map's own
  return std::min(index::ResolveChecks(map.index_options, map.rows()), kSessionSearchChecks);
}

namespace {

SearchMode ResolveMode(const MapSnapshot& map, SearchMode asked) {
  if (asked != SearchMode::kAuto) return asked;
  return map.index->type() == index::IndexType::kExact ? SearchMode::kGlobal : SearchMode::kTracking;
}

}  // namespace

CandidateSearch::CandidateSearch(const MapSnapshot& map, const SessionOptions& opts)
    : map_(map), opts_(opts), mode_(ResolveMode(map, opts.search)), search_checks_(SearchChecks(map, opts)) {}

Status CandidateSearch::Global(const float* q, int checks) {
  since_global_ = 0;
  ++global_searches_;
  const index::MatrixView query(q, 1, map_.stored_dim);
  return map_.index->Search(query, static_cast<size_t>(opts_.candidates), &nn_, checks);
}

Status CandidateSearch::Find(const float* q) {
  if (mode_ != SearchMode::kTracking || !tracking()) return Global(q, search_checks_);
  ++local_searches_;
  DELTAMAP_RETURN_IF_ERROR(Window(q, predicted_));
  if (!GlobalDue()) {
    std::swap(nn_, local_);
    return Status::Ok();
  }
  DELTAMAP_RETURN_IF_ERROR(Global(q, opts_.global_checks));
  MergeGlobalIntoWindow();
  return Status::Ok();
}

// Exact top-K among the rows within +-track_window of `centre` into local_,
// clipped to the traverse that holds it (a diagonal never crosses traverses).
Status CandidateSearch::Window(const float* q, int64_t centre) {
  const index::MatrixView ref = map_.index->vectors();
  centre = std::clamp<int64_t>(centre, 0, static_cast<int64_t>(ref.rows()) - 1);
  const TraverseInfo& ti = map_.traverses[map_.Locate(static_cast<uint64_t>(centre)).first];
  const int64_t sb = static_cast<int64_t>(ti.row_offset), se = sb + static_cast<int64_t>(ti.rows);
  const int64_t lo = std::max(sb, centre - opts_.track_window), hi = std::min(se, centre + opts_.track_window + 1);
  DELTAMAP_RETURN_IF_ERROR(index::CosineDistanceMatrix(
      index::MatrixView(q, 1, ref.dim()), ref.Slice(static_cast<size_t>(lo), static_cast<size_t>(hi - lo)),
      &window_d_));
  scored_.clear();
  for (int64_t i = lo; i < hi; ++i) scored_.emplace_back(window_d_.at(0, static_cast<size_t>(i - lo)), i);
  const size_t K = static_cast<size_t>(opts_.candidates), keep = std::min(K, scored_.size());
  std::partial_sort(scored_.begin(), scored_.begin() + static_cast<long>(keep), scored_.end());
  local_.queries = 1;
  local_.k = K;
  local_.ids.assign(K, -1);
  local_.distances.assign(K, std::numeric_limits<float>::infinity());
  for (size_t j = 0; j < keep; ++j) {
    local_.ids[j] = scored_[j].second;
    local_.distances[j] = scored_[j].first;
  }
  return Status::Ok();
}

// The global top-K (nn_) and the window's (local_) as one list in nn_: one
// entry per reference row, ascending distance, ties by smaller id (the
// index's own order).
void CandidateSearch::MergeGlobalIntoWindow() {
  const size_t K = static_cast<size_t>(opts_.candidates);
  std::vector<std::pair<float, int64_t>>& all = scored_;
  all.clear();
  for (size_t j = 0; j < K; ++j) {
    if (nn_.ids[j] >= 0) all.emplace_back(nn_.distances[j], nn_.ids[j]);
    if (local_.ids[j] >= 0) all.emplace_back(local_.distances[j], local_.ids[j]);
  }
  std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
    return a.second != b.second ? a.second < b.second : a.first < b.first;
  });
  all.erase(std::unique(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.second == b.second; }),
            all.end());
  std::sort(all.begin(), all.end());
  for (size_t j = 0; j < K; ++j) {
    nn_.ids[j] = j < all.size() ? all[j].second : -1;
    nn_.distances[j] = j < all.size() ? all[j].first : std::numeric_limits<float>::infinity();
  }
}

void CandidateSearch::Track(const index::SeqMatch& m) {
  if (m.ref < 0) {
    track_run_ = 0;
    last_ref_ = predicted_ = -1;
    return;
  }
  const bool distinct = m.ratio <= opts_.track_max_ratio;
  const bool on_diagonal = last_ref_ >= 0 && std::llabs(m.ref - last_ref_ - 1) <= 2;
  track_run_ = distinct ? (on_diagonal ? track_run_ + 1 : 1) : 0;
  last_ref_ = m.ref;
  predicted_ = m.ref + std::max<int64_t>(1, std::lround(m.velocity));
}

}  // namespace deltamap::api
