// The wire codec: what the server writes, the clients read back unchanged;
// strict types, integers never truncated.
#include "deltamap/api/wire.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <limits>
#include <map>

#include "../../testing/status_macros.h"

namespace deltamap::api::wire {
namespace {

TEST(WireTest, MapConfigRoundTripsIncludingFlann) {
  MapConfig c;
  c.dim = 4096;
  c.descriptor = index::DescriptorOp::kSmooth;
  c.delta_length = 6;
  c.pca_components = 64;
  c.seqmatch_length = 20;
  c.index = IndexChoice::kFlann;
  c.flann.branching = 16;
  c.flann.iterations = 5;
  c.flann.trees = 2;
  c.flann.checks = 512;
  c.sequence = SequenceMethod::kSeqMatch;
  c.whiten = true;
  auto back = DecodeMapConfig(EncodeMapConfig(c));
  ASSERT_OK(back.status());
  EXPECT_TRUE(*back == c);
  EXPECT_TRUE(back->whiten);
  EXPECT_EQ(back->sequence, SequenceMethod::kSeqMatch);
  // Whitening scales a PCA's components: without a PCA it is refused.
  c.pca_components = 0;
  EXPECT_EQ(ValidateMapConfig(c).code(), StatusCode::kInvalidArgument);
  EXPECT_NE(ValidateMapConfig(c).message().find("whiten"), std::string::npos);
}

TEST(WireTest, MapConfigDefaultsAndStrictFields) {
  auto d = DecodeMapConfig(R"({"dim": 16})");
  ASSERT_OK(d.status());
  EXPECT_EQ(d->sequence, SequenceMethod::kFilter);  // a map created with its dimension only runs the filter
  EXPECT_TRUE(*d == [] {
    MapConfig c;
    c.dim = 16;
    return c;
  }());
  struct Case {
    const char* body;
    const char* names;  // a word the error must contain
  };
  for (const Case& c :
       {Case{R"({})", "dim"}, Case{R"({"dim": 4294967312})", "dim"}, Case{R"({"dim": -3})", "dim"},
        Case{R"({"dim": 16, "delta_length": 4.9})", "delta_length"},
        Case{R"({"dim": 16, "delta_length": "4"})", "delta_length"},
        Case{R"({"dim": 16, "descriptor": 3})", "descriptor"}, Case{R"({"dim": 16, "descriptor": "fancy"})", "fancy"},
        Case{R"({"dim": 16, "flann": {"checks": 1e3}})", "checks"}, Case{R"({"dim": 16, "flann": []})", "flann"},
        Case{R"({"dim": 16, "whiten": 1})", "whiten"}, Case{R"({"dim": 16, "sequence": "best"})", "sequence"},
        Case{R"([1, 2])", "object"}, Case{R"({"dim": 16)", "malformed"}}) {
    auto r = DecodeMapConfig(c.body);
    ASSERT_FALSE(r.ok()) << c.body;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << c.body;
    EXPECT_NE(r.status().message().find(c.names), std::string::npos) << c.body << ": " << r.status().message();
  }
}

TEST(WireTest, MapStatusRoundTrips) {
  MapStatus s;
  s.name = "m";
  s.state = MapState::kBuilding;
  s.progress = 0.25;
  s.phase = "project";
  s.message = "say \"hi\"\n";  // escaped, never broken
  s.generation = 3;
  s.frames = 1000;
  TraverseInfo t;
  t.name = "ref";
  t.frames = 1003;
  t.rows = 1000;
  t.first_centre = 2;
  t.has_positions = true;
  t.frames_crc32 = 0xDEADBEEFu;
  TraverseInfo old = t;  // committed before frames_crc32 was kept
  old.name = "old";
  old.frames_crc32.reset();
  s.traverses = {t, old};
  s.config.dim = 8;
  s.stored_dim = 8;
  s.explained_variance = 0.5;
  s.index_description = "exact";
  s.staging = {{"winter", 4096}};
  s.builds_queued = 2;
  auto back = DecodeMapStatus(EncodeMapStatus(s));
  ASSERT_OK(back.status());
  EXPECT_EQ(back->name, "m");
  EXPECT_EQ(back->state, MapState::kBuilding);
  EXPECT_DOUBLE_EQ(back->progress, 0.25);
  EXPECT_EQ(back->message, s.message);
  EXPECT_EQ(back->generation, 3u);
  ASSERT_EQ(back->traverses.size(), 2u);
  EXPECT_EQ(back->traverses[0].frames_crc32, std::optional<uint32_t>(0xDEADBEEFu));
  EXPECT_FALSE(back->traverses[1].frames_crc32.has_value());
  EXPECT_EQ(back->traverses[0].name, "ref");
  EXPECT_EQ(back->traverses[0].rows, 1000u);
  EXPECT_EQ(back->traverses[0].first_centre, 2);
  EXPECT_TRUE(back->traverses[0].has_positions);
  EXPECT_TRUE(back->config == s.config);
  EXPECT_EQ(back->staging, s.staging);
  EXPECT_EQ(back->builds_queued, 2u);
  auto list = DecodeMapList(EncodeMapList({s, s}));
  ASSERT_OK(list.status());
  EXPECT_EQ(list->size(), 2u);
}

TEST(WireTest, FramesRoundTripWithAndWithoutMatch) {
  FrameAnswer a;
  a.seq = 7;
  a.status = FrameStatus::kMatched;
  a.centre = 5;
  a.has_match = true;
  a.traverse = 0;
  a.traverse_name = "ref";
  a.frame = 42;
  a.score = 0.125;
  a.single_frame_score = 0.25;
  a.ratio = 0.5;
  a.has_position = true;
  a.x = 10;
  a.y = -2;
  a.current_frame_estimate = 45;
  a.ranked = std::vector<int64_t>{42, 43};
  FrameAnswer warm;
  warm.seq = 0;
  auto back = DecodeFrames(EncodeFrames({a, warm}));
  ASSERT_OK(back.status());
  ASSERT_EQ(back->size(), 2u);
  const FrameAnswer& b = (*back)[0];
  EXPECT_EQ(b.seq, 7u);
  EXPECT_EQ(b.status, FrameStatus::kMatched);
  EXPECT_EQ(b.centre, 5);
  EXPECT_TRUE(b.has_match);
  EXPECT_EQ(b.traverse_name, "ref");
  EXPECT_EQ(b.traverse, -1) << "the wire carries the name only";
  EXPECT_FALSE(b.method);
  EXPECT_EQ(b.frame, 42);
  EXPECT_DOUBLE_EQ(b.score, 0.125);
  EXPECT_DOUBLE_EQ(b.ratio, 0.5);
  EXPECT_TRUE(b.has_position);
  EXPECT_DOUBLE_EQ(b.x, 10);
  EXPECT_EQ(b.current_frame_estimate, 45);
  ASSERT_TRUE(b.ranked);
  EXPECT_EQ(*b.ranked, (std::vector<int64_t>{42, 43}));
  const FrameAnswer& w = (*back)[1];
  EXPECT_FALSE(w.has_match);
  EXPECT_EQ(w.status, FrameStatus::kWarmingUp);
  EXPECT_EQ(w.centre, -1);
  EXPECT_FALSE(w.ranked);
  EXPECT_FALSE(DecodeFrames(R"({"frames": [{"seq": -1}]})").ok());
  EXPECT_FALSE(DecodeFrames(R"({"frames": [{"seq": 1, "status": "lost"}]})").ok()) << "an unknown status";
  EXPECT_FALSE(DecodeFrames(R"({"frames": [{"seq": 1, "method": "guess"}]})").ok()) << "an unknown method";
  EXPECT_FALSE(DecodeFrames(R"({"rows": []})").ok());
}

// The frame answer as a JSON tree, built here by hand, independently of the
// codec: what EncodeFrames must give byte for byte (nlohmann sorts the keys).
std::string ReferenceFrames(const std::vector<FrameAnswer>& frames) {
  using OJson = nlohmann::basic_json<std::map, std::vector, std::string, bool, std::int64_t, std::uint64_t, float>;
  OJson all = OJson::array();
  for (const FrameAnswer& f : frames) {
    OJson j = {{"seq", f.seq}, {"status", FrameStatusName(f.status)}, {"centre", f.centre}};
    j["match"] = nullptr;
    j["current_frame_estimate"] = nullptr;
    if (f.has_match) {
      OJson m = {{"traverse", f.traverse_name},
                 {"frame", f.frame},
                 {"score", f.score},
                 {"single_frame_score", f.single_frame_score},
                 {"ratio", f.ratio}};
      m["position"] = f.has_position ? OJson::array({static_cast<float>(f.x), static_cast<float>(f.y)}) : OJson();
      j["match"] = m;
      j["current_frame_estimate"] = f.current_frame_estimate;
    }
    if (f.method) {
      j["method"] = SequenceMethodName(*f.method);
      j["confidence"] = f.confidence;
      j["accepted"] = f.accepted;
      j["velocity"] = f.velocity;
      if (f.revised) j["revised"] = true;
    }
    if (!f.reason.empty()) j["reason"] = f.reason;
    if (f.ranked) j["ranked"] = *f.ranked;
    all.push_back(j);
  }
  return OJson{{"frames", all}}.dump(-1, ' ', false, OJson::error_handler_t::replace);
}

TEST(WireTest, TheFramesWriterGivesTheBytesOfTheJsonTree) {
  std::vector<FrameAnswer> frames;
  FrameAnswer warm;  // warming up: no match, no method
  warm.seq = 0;
  frames.push_back(warm);
  const double values[] = {0.0,
                           -0.0,
                           1.0,
                           0.5,
                           1e-5,
                           1e-4,
                           0.000123456,
                           123456.7,
                           1e20,
                           -3.25,
                           0.1,
                           std::nan(""),
                           std::numeric_limits<double>::infinity()};
  uint64_t seq = 1;
  for (double v : values) {
    FrameAnswer f;
    f.seq = seq++;
    f.status = FrameStatus::kMatched;
    f.centre = static_cast<int64_t>(seq) + 10;
    f.has_match = true;
    f.traverse = 3;
    f.traverse_name = "summer_2024.a-b";
    f.frame = 1234567890123;
    f.score = v;
    f.single_frame_score = 1 - v;
    f.ratio = v * 3;
    f.has_position = seq % 2 == 0;
    f.x = v * 1000;
    f.y = -v;
    f.current_frame_estimate = f.frame + 3;
    f.method = seq % 3 == 0 ? SequenceMethod::kSeqMatch : seq % 3 == 1 ? SequenceMethod::kFilter : SequenceMethod::kRaw;
    f.confidence = v / 2;
    f.accepted = seq % 2 == 1;
    f.velocity = 1 + v;
    f.revised = seq % 4 == 0;
    if (seq % 5 == 0) f.ranked = std::vector<int64_t>{5, -1, 70000000000};
    if (seq % 7 == 0) f.ranked = std::vector<int64_t>{};
    frames.push_back(f);
  }
  FrameAnswer odd = frames.back();  // a name that needs escaping, and invalid UTF-8
  odd.traverse_name = "tab\there \"quoted\" back\\slash \xff\xfe";
  odd.status = FrameStatus::kNoMatch;
  frames.push_back(odd);
  FrameAnswer none;  // no match, a method
  none.seq = 99;
  none.status = FrameStatus::kNoMatch;
  none.method = SequenceMethod::kFilter;
  none.confidence = 0.25;
  frames.push_back(none);
  FrameAnswer failed = none;  // a failure's reason
  failed.seq = 100;
  failed.reason = "Internal: search failed";
  frames.push_back(failed);
  EXPECT_EQ(EncodeFrames(frames), ReferenceFrames(frames));
  EXPECT_EQ(EncodeFrames(frames), EncodeFramesTree(frames));
  EXPECT_EQ(EncodeFrames({}), ReferenceFrames({}));
  for (const auto& f : frames) EXPECT_EQ(EncodeFrames({f}), ReferenceFrames({f})) << f.seq;
  // And it decodes to what went in (the finite ones: a null score is refused).
  const std::vector<FrameAnswer> finite(frames.begin(), frames.begin() + 12);
  auto back = DecodeFrames(EncodeFrames(finite));
  ASSERT_OK(back.status());
  ASSERT_EQ(back->size(), finite.size());
  EXPECT_EQ((*back)[5].frame, 1234567890123);
  EXPECT_EQ((*back)[5].revised, frames[5].revised);
}

TEST(WireTest, SessionOptionsAreStrict) {
  SessionOptions o;
  o.seqmatch_length = 20;
  o.candidates = 5;
  o.search = SearchMode::kGlobal;
  o.track_max_ratio = 0.75f;
  o.sequence = SequenceMethod::kFilter;
  o.min_confidence = 0.8f;
  o.lag = 2;
  o.velocities = {0.8, 1.0, 1.25};
  auto back = DecodeSessionOptions(EncodeSessionOptions(o));
  ASSERT_OK(back.status());
  EXPECT_EQ(back->sequence, SequenceMethod::kFilter);
  EXPECT_FLOAT_EQ(back->min_confidence, 0.8f);
  EXPECT_EQ(back->lag, 2);
  EXPECT_EQ(back->velocities, o.velocities);
  EXPECT_FALSE(DecodeSessionOptions(EncodeSessionOptions(SessionOptions{})).value().sequence.has_value());
  EXPECT_FALSE(DecodeSessionOptions(R"({"sequence": "fastest"})").ok());
  EXPECT_FALSE(DecodeSessionOptions(R"({"velocities": 1.0})").ok());
  EXPECT_FALSE(DecodeSessionOptions(R"({"velocities": ["1"]})").ok());
  EXPECT_FALSE(DecodeSessionOptions(R"({"lag": 1.5})").ok());
  EXPECT_EQ(back->seqmatch_length, 20);
  EXPECT_EQ(back->candidates, 5);
  EXPECT_EQ(back->search, SearchMode::kGlobal);
  EXPECT_FLOAT_EQ(back->track_max_ratio, 0.75f);
  ASSERT_OK(DecodeSessionOptions("").status());
  EXPECT_FALSE(DecodeSessionOptions(R"({"candidates": 2.5})").ok());
  EXPECT_FALSE(DecodeSessionOptions(R"({"candidates": 99999999999})").ok());
  EXPECT_FALSE(DecodeSessionOptions(R"({"search": "sideways"})").ok());
  EXPECT_FALSE(DecodeSessionOptions(R"({"max_ratio": "0.5"})").ok());
}

TEST(WireTest, ErrorBodyRoundTrips) {
  auto e = DecodeError(EncodeError({"FailedPrecondition", "expected seq 10, got 12 (gap)", "req-7", 10}));
  ASSERT_OK(e.status());
  EXPECT_EQ(e->code, "FailedPrecondition");
  EXPECT_EQ(e->request_id, "req-7");
  ASSERT_TRUE(e->expected_seq);
  EXPECT_EQ(*e->expected_seq, 10u);
  auto plain = DecodeError(EncodeError({"NotFound", "no map", "r", std::nullopt}));
  ASSERT_OK(plain.status());
  EXPECT_FALSE(plain->expected_seq);
}

TEST(WireTest, JsonDescriptorsNeedRectangularNumbers) {
  std::optional<uint64_t> seq;
  auto m = DecodeDescriptorsJson(R"({"descriptors": [[1, 2], [3, 4]], "seq": 9})", "descriptors", 2, &seq);
  ASSERT_OK(m.status());
  EXPECT_EQ(m->rows(), 2u);
  EXPECT_FLOAT_EQ(m->at(1, 0), 3.0f);
  ASSERT_TRUE(seq);
  EXPECT_EQ(*seq, 9u);
  EXPECT_EQ(DecodeDescriptorsJson(R"({"descriptors": [[1, 2, 3]]})", "descriptors", 2, nullptr).status().code(),
            StatusCode::kUnprocessable);
  EXPECT_EQ(DecodeDescriptorsJson(R"({"descriptors": [[1, 2], [3]]})", "descriptors", 0, nullptr).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeDescriptorsJson(R"({"descriptors": [[1, "x"]]})", "descriptors", 0, nullptr).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_FALSE(DecodeDescriptorsJson(R"({"descriptors": [[1]], "seq": -1})", "descriptors", 0, &seq).ok());
}

}  // namespace
}  // namespace deltamap::api::wire
