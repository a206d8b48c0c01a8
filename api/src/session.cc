#include "deltamap/api/session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

namespace deltamap::api {

int SearchChecks(const MapSnapshot& map, const SessionOptions& opts) {
  if (opts.search_checks > 0 || map.index_options.checks > 0) return opts.search_checks;  // 0: the map's own
  return std::min(index::ResolveChecks(map.index_options, map.rows()), kSessionSearchChecks);
}

FrameStream::FrameStream(std::shared_ptr<const MapSnapshot> map, const SessionOptions& opts)
    : map_(std::move(map)),
      opts_(opts),
      mode_(opts.search != SearchMode::kAuto                  ? opts.search
            : map_->index->type() == index::IndexType::kExact ? SearchMode::kGlobal
                                                              : SearchMode::kTracking),
      space_(map_->space()),
      stream_(space_),
      method_(ResolveMethod(*map_, opts)),
      min_confidence_(opts.min_confidence >= 0             ? opts.min_confidence
                      : method_ == SequenceMethod::kFilter ? 0.9f
                                                           : 0.5f),
      search_checks_(SearchChecks(*map_, opts)) {
  out_.resize(map_->stored_dim);
  if (method_ == SequenceMethod::kFilter) {
    index::FilterOptions fo;
    if (opts_.lag >= 0) fo.lag = opts_.lag;
    if (map_->rows() > opts_.dense_filter_max_rows) {
      index::SparseFilterOptions so;
      so.filter = fo;
      sparse_ = std::make_unique<index::SparseSequenceFilter>(map_->index->vectors(), so, map_->segment_starts,
                                                              map_->delta_norm);
      return;
    }
    filter_ = std::make_unique<index::SequenceFilter>(map_->rows(), fo, map_->segment_starts, map_->delta_norm);
    return;
  }
  index::SeqMatchOptions so;
  so.length = opts_.seqmatch_length > 0 ? opts_.seqmatch_length : map_->config.seqmatch_length;
  so.alignment = index::SeqAlignment::kCausal;
  so.top_k = 1;
  so.velocities = opts_.velocities;
  matcher_ = std::make_unique<index::CausalSeqMatcher>(map_->index->vectors(), so, map_->segment_starts);
}

FrameResult FrameStream::Push(const float* frame, uint64_t seq) {
  std::vector<FrameResult> out;
  PushBatch(index::MatrixView(frame, 1, map_->config.dim), seq, &out);
  return out[0];
}

void FrameStream::PushBatch(index::MatrixView frames, uint64_t seq, std::vector<FrameResult>* out) {
  // Row-stable projection: a frame's projection never depends on how the
  // vehicle batched it.
  const index::MatrixView projected =
      stream_.Project(frames, index::MapSpace::Stream::Projection::kRowStable, &projected_);
  for (size_t r = 0; r < projected.rows(); ++r) PushProjected(projected.row(r), seq + r, out);
}

void FrameStream::PushProjected(const float* projected, uint64_t seq, std::vector<FrameResult>* out) {
  FrameResult r;
  r.seq = seq;
  r.method = method_;
  float norm = 0.0f;
  if (!stream_.Next(projected, out_.data(), &norm)) {  // warming up
    out->push_back(r);
    return;
  }
  r.centre = static_cast<int64_t>(seq) - stream_.lag();
  if (method_ == SequenceMethod::kFilter) {
    if (sparse_)
      SparseFrame(r, norm, out);
    else
      FilterFrame(r, norm, out);
    return;
  }
  out->push_back(SeqMatchFrame(std::move(r)));
}

// Where reference row `row` is (traverse, frame, position) and where the
// vehicle is now (the centre's match advanced by the frames from r->centre
// to r->seq at `velocity`). REQUIRES r->centre set.
void FrameStream::Place(int64_t row, float velocity, FrameResult* r) const {
  auto [t, fr] = map_->Locate(static_cast<uint64_t>(row));
  const TraverseInfo& ti = map_->traverses[t];
  r->has_match = true;
  r->traverse = static_cast<int64_t>(t);
  r->traverse_name = ti.name;
  r->frame = fr;
  r->velocity = velocity;
  if (t < map_->positions.size() && !map_->positions[t].empty()) {
    r->has_position = true;
    r->x = map_->positions[t][2 * static_cast<size_t>(fr)];
    r->y = map_->positions[t][2 * static_cast<size_t>(fr) + 1];
  }
  const int64_t behind = static_cast<int64_t>(r->seq) - r->centre;  // frames from the centre to the newest
  const int64_t ahead = static_cast<int64_t>(std::lround(static_cast<double>(behind) * velocity));
  r->current_frame_estimate = std::min<int64_t>(fr + ahead, static_cast<int64_t>(ti.frames) - 1);
}

FrameResult FrameStream::SeqMatchFrame(FrameResult r) {
  if (!FindCandidates().ok()) {
    UpdateTrack(index::SeqMatch{});
    r.status = FrameStatus::kNoMatch;
    return r;
  }
  const index::SeqMatch m = matcher_->Push(out_.data(), nn_.ids, nn_.distances);
  UpdateTrack(m);
  if (m.ref < 0) {
    r.status = FrameStatus::kNoMatch;
    return r;
  }
  Place(m.ref, m.velocity, &r);
  r.score = m.score;
  r.single_frame_score = m.single_frame_score;
  r.ratio = m.ratio;
  r.status = m.ratio <= opts_.max_ratio ? FrameStatus::kMatched : FrameStatus::kNoMatch;
  r.confidence = std::clamp(1.0f - m.ratio, 0.0f, 1.0f);
  r.accepted = r.status == FrameStatus::kMatched && r.confidence >= min_confidence_;
  return r;
}

Status FrameStream::FindCandidates() {
  const size_t K = static_cast<size_t>(opts_.candidates);
  const index::MatrixView q(out_.data(), 1, map_->stored_dim);
  if (mode_ != SearchMode::kTracking || !tracking()) {
    since_global_ = 0;
    ++global_searches_;
    return map_->index->Search(q, K, &nn_, search_checks_);
  }
  ++local_searches_;
  SearchWindow(predicted_, K, &local_);
  if (++since_global_ < opts_.global_every) {
    std::swap(nn_, local_);
    return Status::Ok();
  }
  since_global_ = 0;
  ++global_searches_;
  DELTAMAP_RETURN_IF_ERROR(map_->index->Search(q, K, &nn_, opts_.global_checks));
  // Merge the two top-K lists: one entry per reference row, ascending
  // distance, ties by smaller id (the index's own order).
  std::vector<std::pair<float, int64_t>> all;
  all.reserve(2 * K);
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
  return Status::Ok();
}

// Exact top-K among the reference rows within +-track_window of `centre`,
// clipped to the traverse that holds it (a diagonal never crosses traverses).
void FrameStream::SearchWindow(int64_t centre, size_t K, index::Neighbors* out) const {
  const index::MatrixView ref = map_->index->vectors();
  centre = std::clamp<int64_t>(centre, 0, static_cast<int64_t>(ref.rows()) - 1);
  const TraverseInfo& ti = map_->traverses[map_->Locate(static_cast<uint64_t>(centre)).first];
  const int64_t sb = static_cast<int64_t>(ti.row_offset), se = sb + static_cast<int64_t>(ti.rows);
  const int64_t lo = std::max(sb, centre - opts_.track_window), hi = std::min(se, centre + opts_.track_window + 1);
  index::Matrix d;
  (void)index::CosineDistanceMatrix(index::MatrixView(out_.data(), 1, ref.dim()),
                                    ref.Slice(static_cast<size_t>(lo), static_cast<size_t>(hi - lo)), &d);
  std::vector<std::pair<float, int64_t>> scored;
  scored.reserve(static_cast<size_t>(hi - lo));
  for (int64_t i = lo; i < hi; ++i) scored.emplace_back(d.at(0, static_cast<size_t>(i - lo)), i);
  const size_t keep = std::min(K, scored.size());
  std::partial_sort(scored.begin(), scored.begin() + static_cast<long>(keep), scored.end());
  out->queries = 1;
  out->k = K;
  out->ids.assign(K, -1);
  out->distances.assign(K, std::numeric_limits<float>::infinity());
  for (size_t j = 0; j < keep; ++j) {
    out->ids[j] = scored[j].second;
    out->distances[j] = scored[j].first;
  }
}

void FrameStream::UpdateTrack(const index::SeqMatch& m) {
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

SessionManager::SessionManager(const MapStore& store, SessionLimits limits, Clock clock)
    : store_(store), limits_(limits), clock_(std::move(clock)) {}

double SessionManager::Now() const {
  if (clock_) return clock_();
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// "{map}~{node}~" and 128 bits from the kernel's CSPRNG (getrandom /
// /dev/urandom) as 32 hex digits: a proxy routes on the first two fields,
// and ids cannot be guessed, so a session cannot be hijacked by counting.
std::string SessionManager::NewSessionId(const std::string& map) const {
  static const char* kHex = "0123456789abcdef";
  std::random_device urandom("/dev/urandom");
  std::string id = map + "~" + limits_.node_id + "~";
  for (int w = 0; w < 4; ++w) {
    const uint32_t v = urandom();
    for (int i = 7; i >= 0; --i) id.push_back(kHex[(v >> (4 * i)) & 15]);
  }
  return id;
}

Result<SessionInfo> SessionManager::Open(const std::string& map, const SessionOptions& opts, double* retry_after_s) {
  if (opts.seqmatch_length < 0 || opts.seqmatch_length > 1000)
    return Status::InvalidArgument("seqmatch_length must be in [0, 1000]");
  if (opts.candidates < 1 || opts.candidates > 1000) return Status::InvalidArgument("candidates must be in [1, 1000]");
  if (!(opts.max_ratio > 0) || opts.max_ratio > 1.0f) return Status::InvalidArgument("max_ratio must be in (0, 1]");
  if (opts.track_window < 1 || opts.track_window > 100000)
    return Status::InvalidArgument("track_window must be in [1, 100000]");
  if (opts.global_every < 1 || opts.global_every > 100000)
    return Status::InvalidArgument("global_every must be in [1, 100000]");
  if (opts.global_checks < 0 || opts.global_checks > 1000000)
    return Status::InvalidArgument("global_checks must be in [0, 1000000]");
  if (opts.search_checks < 0 || opts.search_checks > 1000000)
    return Status::InvalidArgument("search_checks must be in [0, 1000000]");
  if (!(opts.track_max_ratio > 0) || opts.track_max_ratio > 1.0f) {
    return Status::InvalidArgument("track_max_ratio must be in (0, 1]");
  }
  DELTAMAP_ASSIGN_OR_RETURN(MapStatus st, store_.GetStatus(map));
  auto snap = store_.Snapshot(map);
  if (!snap) {
    return Status::FailedPrecondition("map '" + map + "' is " + MapStateName(st.state) + "; sessions need a ready map");
  }
  if (opts.min_confidence > 1.0f || (opts.min_confidence < 0.0f && opts.min_confidence != -1.0f) ||
      !(opts.min_confidence == opts.min_confidence)) {
    return Status::InvalidArgument("min_confidence must be in [0, 1] (or -1 for the method's default)");
  }
  if (opts.lag < -1 || opts.lag > 20) return Status::InvalidArgument("lag must be in [0, 20] (or -1 for 3)");
  DELTAMAP_RETURN_IF_ERROR(CheckVelocities(opts.velocities));
  Expire();
  std::lock_guard<std::mutex> l(mu_);
  if (sessions_.size() >= limits_.max_sessions) {
    if (retry_after_s) *retry_after_s = std::max(1.0, limits_.idle_ttl_s / 10);
    return Status::ResourceExhausted("too many sessions (" + std::to_string(limits_.max_sessions) + ")");
  }
  auto s = std::make_shared<Session>();
  s->id = NewSessionId(map);
  s->map = map;
  s->opts = opts;
  s->generation = snap->generation;
  s->map_id = snap->id;
  s->stream = std::make_unique<FrameStream>(snap, opts);
  s->last_used = Now();
  sessions_[s->id] = s;
  SessionInfo info;
  info.id = s->id;
  info.map = map;
  info.dim = static_cast<uint32_t>(s->stream->dim());
  info.generation = s->generation;
  info.expires_in_s = limits_.idle_ttl_s;
  info.options = opts;
  info.search = s->stream->search_mode();
  return info;
}

Result<std::shared_ptr<SessionManager::Session>> SessionManager::Find(const std::string& id) const {
  std::lock_guard<std::mutex> l(mu_);
  auto it = sessions_.find(id);
  if (it == sessions_.end()) return Status::NotFound("session '" + id + "' does not exist (or expired)");
  SessionIdParts parts;
  if (!ParseSessionId(id, &parts) || parts.map != it->second->map) {  // never for an id this node made
    return Status::NotFound("session '" + id + "' does not name its map");
  }
  return it->second;
}

Result<std::vector<FrameResult>> SessionManager::Post(const std::string& id, uint64_t seq, index::MatrixView frames,
                                                      uint64_t* expected_seq) {
  DELTAMAP_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Find(id));
  std::lock_guard<std::mutex> sl(s->mu);
  s->last_used = Now();
  const auto current = store_.MapId(s->map);
  if (!current.ok() || *current != s->map_id) {
    (void)Close(id);
    return Status::Gone("map '" + s->map + "' was deleted after session '" + id +
                        "' opened; the session is closed (open a new one on the map)");
  }
  if (frames.rows() == 0) return Status::Unprocessable("batch has no frames");
  if (frames.rows() > limits_.max_batch_frames) {
    return Status::ResourceExhausted("batch of " + std::to_string(frames.rows()) + " frames exceeds the limit of " +
                                     std::to_string(limits_.max_batch_frames));
  }
  if (seq == s->last_seq && frames.rows() == s->last_rows) return s->last_results;  // a retry
  if (seq != s->next_seq) {
    if (expected_seq) *expected_seq = s->next_seq;
    return Status::FailedPrecondition("expected seq " + std::to_string(s->next_seq) + ", got " + std::to_string(seq) +
                                      (seq < s->next_seq ? " (already applied)" : " (gap)"));
  }
  if (frames.dim() != s->stream->dim()) {
    return Status::Unprocessable("dimension mismatch: map '" + s->map + "' takes " + std::to_string(s->stream->dim()) +
                                 "-D descriptors, batch has " + std::to_string(frames.dim()));
  }
  const int64_t bad = index::FirstNonFiniteRow(frames);
  if (bad >= 0)
    return Status::Unprocessable("frame " + std::to_string(seq + static_cast<uint64_t>(bad)) + " contains NaN or Inf");
  std::vector<FrameResult> out;
  out.reserve(frames.rows());
  s->stream->PushBatch(frames, seq, &out);
  s->last_seq = seq;
  s->last_rows = frames.rows();
  s->last_results = out;
  s->next_seq = seq + frames.rows();
  for (const FrameResult& f : out) {
    TracePoint t;
    t.seq = f.seq;
    t.centre = f.centre;
    t.traverse = f.has_match ? f.traverse : -1;
    t.frame = f.has_match ? f.frame : -1;
    t.status = f.status;
    t.confidence = f.confidence;
    t.accepted = f.accepted;
    t.revised = f.revised;
    s->trace.push_back(t);
    if (s->trace.size() > kSessionTraceLength) s->trace.pop_front();
  }
  return out;
}

SessionInfo SessionManager::InfoOf(const Session& s) const {
  SessionInfo info;
  info.id = s.id;
  info.map = s.map;
  info.dim = static_cast<uint32_t>(s.stream->dim());
  info.generation = s.generation;
  info.next_seq = s.next_seq;
  info.frames = s.next_seq;
  info.idle_seconds = Now() - s.last_used;
  info.expires_in_s = std::max(0.0, limits_.idle_ttl_s - info.idle_seconds);
  info.options = s.opts;
  info.search = s.stream->search_mode();
  info.tracking = s.stream->tracking();
  info.global_searches = s.stream->global_searches();
  info.local_searches = s.stream->local_searches();
  return info;
}

Result<SessionInfo> SessionManager::Get(const std::string& id) {
  DELTAMAP_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Find(id));
  std::lock_guard<std::mutex> sl(s->mu);
  return InfoOf(*s);
}

std::vector<SessionInfo> SessionManager::List() const {
  std::vector<std::shared_ptr<Session>> all;
  {
    std::lock_guard<std::mutex> l(mu_);
    for (const auto& [id, s] : sessions_) all.push_back(s);
  }
  std::vector<SessionInfo> out;
  out.reserve(all.size());
  for (const auto& s : all) {
    std::lock_guard<std::mutex> sl(s->mu);
    out.push_back(InfoOf(*s));
  }
  return out;
}

Result<std::vector<TracePoint>> SessionManager::Trace(const std::string& id, uint64_t since_seq,
                                                      SessionInfo* info) const {
  DELTAMAP_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Find(id));
  std::lock_guard<std::mutex> sl(s->mu);
  if (info) *info = InfoOf(*s);
  std::vector<TracePoint> out;
  for (const TracePoint& t : s->trace) {
    if (t.seq >= since_seq) out.push_back(t);
  }
  return out;
}

Status SessionManager::Close(const std::string& id) {
  std::lock_guard<std::mutex> l(mu_);
  if (sessions_.erase(id) == 0) return Status::NotFound("session '" + id + "' does not exist (or expired)");
  return Status::Ok();
}

size_t SessionManager::Expire() {
  const double now = Now();
  std::lock_guard<std::mutex> l(mu_);
  size_t n = 0;
  for (auto it = sessions_.begin(); it != sessions_.end();) {
    if (now - it->second->last_used > limits_.idle_ttl_s) {
      it = sessions_.erase(it);
      ++n;
    } else {
      ++it;
    }
  }
  evictions_ += n;
  return n;
}

size_t SessionManager::size() const {
  std::lock_guard<std::mutex> l(mu_);
  return sessions_.size();
}

uint64_t SessionManager::evictions() const {
  std::lock_guard<std::mutex> l(mu_);
  return evictions_;
}

}  // namespace deltamap::api
