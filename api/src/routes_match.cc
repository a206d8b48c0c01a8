// Batch matching of a whole query traverse, and its distance matrix.
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>

#include "deltamap/api/matcher.h"
#include "deltamap/api/wire.h"
#include "deltamap/index/npy.h"
#include "handler_util.h"
#include "router.h"

namespace deltamap::api {
namespace {

Result<MatchParams> ParamsOf(const HttpRequest& req) {
  MatchParams mp;
  DELTAMAP_ASSIGN_OR_RETURN(uint64_t ls, QueryInt(req, "seqmatch_length", false, 0));
  DELTAMAP_ASSIGN_OR_RETURN(uint64_t k, QueryInt(req, "candidates", false, 10));
  if (ls > 1000) return Status::InvalidArgument("seqmatch_length must be in [0, 1000]");
  if (k < 1 || k > 1000) return Status::InvalidArgument("candidates must be in [1, 1000]");
  mp.seqmatch_length = static_cast<int>(ls);
  mp.candidates = static_cast<int>(k);
  mp.causal = QueryFlag(req, "causal");
  if (req.query.count("sequence")) {
    DELTAMAP_ASSIGN_OR_RETURN(mp.sequence, ParseSequenceMethod(req.query.at("sequence")));
  }
  DELTAMAP_ASSIGN_OR_RETURN(uint64_t lag, QueryInt(req, "lag", false, 3));
  if (lag > 20) return Status::InvalidArgument("lag must be in [0, 20]");
  mp.lag = static_cast<int>(lag);
  if (req.query.count("velocities")) {
    std::stringstream in(req.query.at("velocities"));
    for (std::string tok; std::getline(in, tok, ',');) {
      char* end = nullptr;
      const double v = std::strtod(tok.c_str(), &end);
      if (tok.empty() || end != tok.c_str() + tok.size()) {
        return Status::InvalidArgument("velocities must be a comma-separated list of numbers");
      }
      mp.velocities.push_back(v);
    }
    DELTAMAP_RETURN_IF_ERROR(CheckVelocities(mp.velocities));
  }
  mp.ranked = QueryFlag(req, "ranked");
  if (req.query.count("seqmatch_length") && ls == 0 && !mp.sequence) mp.sequence = SequenceMethod::kSeqMatch;
  return mp;
}

// N x 6 float64: query frame, traverse (-1 none), frame, score, single-frame score, ratio.
HttpResponse MatchesNpy(const std::vector<FrameAnswer>& m) {
  std::vector<double> v;
  v.reserve(m.size() * 6);
  for (const auto& f : m) {
    v.insert(v.end(), {static_cast<double>(f.seq), static_cast<double>(f.traverse), static_cast<double>(f.frame),
                       f.has_match ? f.score : NAN, f.has_match ? f.single_frame_score : NAN,
                       f.has_match ? f.ratio : 1.0});
  }
  HttpResponse r;
  r.content_type = "application/x-npy";
  r.body = index::EncodeNpyDoubles(v, m.size(), 6);
  return r;
}

// A batch match's frames by outcome: a SeqMatch match is always `matched`
// (the batch path has no confidence threshold), a session method's match
// below its threshold `low_confidence`; frames without a descriptor count
// as no match.
FrameOutcomes OutcomesOf(const std::vector<FrameAnswer>& m) {
  FrameOutcomes o;
  for (const auto& f : m) {
    if (!f.has_match) {
      ++o.no_match;
    } else if (f.status == FrameStatus::kStationary) {
      ++o.stationary;
    } else {
      ++(f.method && !f.accepted ? o.low_confidence : o.matched);
    }
  }
  return o;
}

HttpResponse Match(const Call& c) {
  auto ready = ReadySnapshot(c.svc.store, c.param("map"));
  if (!ready.ok()) return Fail(c, ready.status());
  const std::shared_ptr<const MapSnapshot> snap = std::move(ready).value();
  auto frames = ParseDescriptors(c.req, snap->config.dim);
  if (!frames.ok()) return Fail(c, frames.status());
  auto params = ParamsOf(c.req);
  if (!params.ok()) return Fail(c, params.status());
  params->stop = c.req.stop;
  const size_t entries = frames->rows() * static_cast<size_t>(params->candidates);
  if (entries > c.svc.opts.max_match_entries) {
    return Fail(c,
                Status::ResourceExhausted(std::to_string(frames->rows()) + " query frames x " +
                                          std::to_string(params->candidates) + " candidates exceeds the limit of " +
                                          std::to_string(c.svc.opts.max_match_entries) +
                                          " candidate entries per match; send fewer frames or candidates"),
                413);
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto m = MatchQuery(*snap, frames->view(), *params);
  if (!m.ok()) return Fail(c, m.status());
  ObserveFrames(c.svc.opts, MatchKind::kBatchMatch, OutcomesOf(*m),
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  if (c.req.header("accept").find("application/x-npy") != std::string::npos) return MatchesNpy(*m);
  return JsonResponse(200, wire::EncodeFrames(*m));
}

HttpResponse Distances(const Call& c) {
  const std::string& map = c.param("map");
  auto ready = ReadySnapshot(c.svc.store, map);
  if (!ready.ok()) return Fail(c, ready.status());
  const std::shared_ptr<const MapSnapshot> snap = std::move(ready).value();
  auto frames = ParseDescriptors(c.req, snap->config.dim);
  if (!frames.ok()) return Fail(c, frames.status());
  size_t ti = 0;
  if (c.req.query.count("traverse")) {
    const std::string& name = c.req.query.at("traverse");
    ti = snap->traverses.size();
    for (size_t i = 0; i < snap->traverses.size(); ++i) {
      if (snap->traverses[i].name == name) ti = i;
    }
    if (ti == snap->traverses.size())
      return Fail(c, Status::NotFound("map '" + map + "' has no traverse '" + name + "'"));
  }
  auto d = DistanceMatrix(*snap, frames->view(), ti, c.svc.opts.max_distance_entries, c.req.stop);
  if (!d.ok()) return Fail(c, d.status());
  HttpResponse r;
  r.content_type = "application/x-npy";
  r.body = index::EncodeNpy(d->view());
  return r;
}

}  // namespace

std::vector<Route> MatchRoutes() {
  return {
      {"POST", "/v1/maps/{map}/match", Role::kVehicle, BodySize::kLarge, Match, Lane::kHeavy},
      {"POST", "/v1/maps/{map}/distances", Role::kVehicle, BodySize::kLarge, Distances, Lane::kHeavy},
  };
}

}  // namespace deltamap::api
