// The wire codec of frame answers ({"frames": [...]} of a session batch and
// of a batch match): FromFrameResult, the direct writer EncodeFrames, the
// JSON tree it is held to (EncodeFramesTree) and DecodeFrames.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>

#include "deltamap/api/wire.h"
#include "wire_json.h"

namespace deltamap::api::wire {
namespace {

OJson FrameJson(const FrameAnswer& f) {
  OJson j = {{"seq", f.seq}, {"status", f.status}, {"centre", f.centre}};
  if (f.has_match) {
    OJson m = {{"traverse", f.traverse},
               {"frame", f.frame},
               {"score", static_cast<float>(f.score)},
               {"single_frame_score", static_cast<float>(f.single_frame_score)},
               {"ratio", static_cast<float>(f.ratio)}};
    m["position"] = f.has_position ? OJson::array({static_cast<float>(f.x), static_cast<float>(f.y)}) : OJson();
    j["match"] = m;
    j["current_frame_estimate"] = f.current_frame_estimate;
  } else {
    j["match"] = nullptr;
    j["current_frame_estimate"] = nullptr;
  }
  if (!f.method.empty()) {
    j["method"] = f.method;
    j["confidence"] = static_cast<float>(f.confidence);
    j["accepted"] = f.accepted;
    j["velocity"] = static_cast<float>(f.velocity);
    if (f.revised) j["revised"] = true;
  }
  if (f.ranked) j["ranked"] = *f.ranked;
  return j;
}

Status MatchFromJson(const Json& m, FrameAnswer* f) {
  if (!m.is_object()) return Status::InvalidArgument("'match' must be an object or null");
  f->has_match = true;
  DELTAMAP_RETURN_IF_ERROR(ReadString(m, "traverse", &f->traverse));
  DELTAMAP_RETURN_IF_ERROR(ReadInt(m, "frame", -1, std::numeric_limits<int64_t>::max(), &f->frame));
  DELTAMAP_RETURN_IF_ERROR(ReadDouble(m, "score", &f->score));
  DELTAMAP_RETURN_IF_ERROR(ReadDouble(m, "single_frame_score", &f->single_frame_score));
  DELTAMAP_RETURN_IF_ERROR(ReadDouble(m, "ratio", &f->ratio));
  const auto pos = m.find("position");
  if (pos != m.end() && pos->is_array() && pos->size() == 2 && (*pos)[0].is_number() && (*pos)[1].is_number()) {
    f->has_position = true;
    f->x = (*pos)[0].get<double>();
    f->y = (*pos)[1].get<double>();
  }
  return Status::Ok();
}

Status FrameFromJson(const Json& j, FrameAnswer* f) {
  if (!j.is_object()) return Status::InvalidArgument("a frame must be an object");
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max();
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "seq", &f->seq));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "status", &f->status));
  DELTAMAP_RETURN_IF_ERROR(ReadInt(j, "centre", -1, kMax, &f->centre));
  if (j.contains("match") && !j["match"].is_null()) DELTAMAP_RETURN_IF_ERROR(MatchFromJson(j["match"], f));
  if (j.contains("current_frame_estimate") && !j["current_frame_estimate"].is_null()) {
    DELTAMAP_RETURN_IF_ERROR(ReadInt(j, "current_frame_estimate", -1, kMax, &f->current_frame_estimate));
  }
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "method", &f->method));
  DELTAMAP_RETURN_IF_ERROR(ReadDouble(j, "confidence", &f->confidence));
  if (j.contains("accepted")) {
    if (!j["accepted"].is_boolean()) return Status::InvalidArgument("'accepted' must be a boolean");
    f->accepted = j["accepted"].get<bool>();
  }
  DELTAMAP_RETURN_IF_ERROR(ReadDouble(j, "velocity", &f->velocity));
  if (j.contains("revised")) {
    if (!j["revised"].is_boolean()) return Status::InvalidArgument("'revised' must be a boolean");
    f->revised = j["revised"].get<bool>();
  }
  if (j.contains("ranked")) {
    if (!j["ranked"].is_array()) return Status::InvalidArgument("'ranked' must be an array");
    f->ranked.emplace();
    for (const Json& x : j["ranked"]) {
      if (!x.is_number_integer()) return Status::InvalidArgument("'ranked' must hold integers");
      f->ranked->push_back(x.get<int64_t>());
    }
  }
  return Status::Ok();
}

}  // namespace

FrameAnswer FromFrameResult(const FrameResult& f) {
  FrameAnswer a;
  a.seq = f.seq;
  a.status = FrameStatusName(f.status);
  a.centre = f.centre;
  a.has_match = f.has_match;
  a.traverse = f.traverse_name;
  a.frame = f.frame;
  a.score = f.score;
  a.single_frame_score = f.single_frame_score;
  a.ratio = f.ratio;
  a.has_position = f.has_position;
  a.x = f.x;
  a.y = f.y;
  a.current_frame_estimate = f.current_frame_estimate;
  if (f.status != FrameStatus::kWarmingUp) {
    a.method = SequenceMethodName(f.method);
    a.confidence = f.confidence;
    a.accepted = f.accepted;
    a.velocity = f.velocity;
    a.revised = f.revised;
  }
  return a;
}

namespace {

// The session path's answer written straight into one string: the same
// bytes as Dump() of FrameJson (keys in the same sorted order, floats
// through nlohmann's own shortest float32 formatting, non-finite as null),
// without building a JSON tree per frame (test
// WireTest.TheFramesWriterGivesTheBytesOfTheJsonTree).
class FramesWriter {
 public:
  explicit FramesWriter(size_t frames) { out_.reserve(16 + frames * 320); }
  // An object's braces; Key() writes the comma before every key but its first.
  void Open() {
    out_.push_back('{');
    first_ = true;
  }
  void Close() {
    out_.push_back('}');
    first_ = false;  // an object is a key's value (or an array element, which writes its own comma)
  }
  void Key(std::string_view k) {
    if (!first_) out_.push_back(',');
    first_ = false;
    out_.push_back('"');
    out_.append(k);
    out_.append("\":");
  }
  void Str(std::string_view v) {
    const bool plain = std::all_of(v.begin(), v.end(), [](char ch) {
      return static_cast<unsigned char>(ch) >= 0x20 && static_cast<unsigned char>(ch) < 0x7f && ch != '"' && ch != '\\';
    });
    if (!plain) {
      out_.append(Dump(OJson(std::string(v))));
      return;
    }
    out_.push_back('"');
    out_.append(v);
    out_.push_back('"');
  }
  template <typename T>
  void Int(T v) {
    char buf[24];
    out_.append(buf, std::to_chars(buf, buf + sizeof(buf), v).ptr);
  }
  void Float(double v) {
    const float f = static_cast<float>(v);
    if (!std::isfinite(f)) {
      out_.append("null");
      return;
    }
    char buf[64];
    out_.append(buf, nlohmann::detail::to_chars(buf, buf + sizeof(buf), f));
  }
  void Bool(bool v) { out_.append(v ? "true" : "false"); }
  void Raw(std::string_view v) { out_.append(v); }
  std::string Take() { return std::move(out_); }

 private:
  std::string out_;
  bool first_ = true;
};

void WriteMatch(const FrameAnswer& f, FramesWriter& w) {
  w.Open();
  w.Key("frame");
  w.Int(f.frame);
  w.Key("position");
  if (f.has_position) {
    w.Raw("[");
    w.Float(f.x);
    w.Raw(",");
    w.Float(f.y);
    w.Raw("]");
  } else {
    w.Raw("null");
  }
  w.Key("ratio");
  w.Float(f.ratio);
  w.Key("score");
  w.Float(f.score);
  w.Key("single_frame_score");
  w.Float(f.single_frame_score);
  w.Key("traverse");
  w.Str(f.traverse);
  w.Close();
}

// Keys in std::map order, as FrameJson's tree prints them.
void WriteFrame(const FrameAnswer& f, FramesWriter& w) {
  const bool seq = !f.method.empty();
  w.Open();
  if (seq) {
    w.Key("accepted");
    w.Bool(f.accepted);
  }
  w.Key("centre");
  w.Int(f.centre);
  if (seq) {
    w.Key("confidence");
    w.Float(f.confidence);
  }
  w.Key("current_frame_estimate");
  if (f.has_match) {
    w.Int(f.current_frame_estimate);
  } else {
    w.Raw("null");
  }
  w.Key("match");
  if (f.has_match) {
    WriteMatch(f, w);
  } else {
    w.Raw("null");
  }
  if (seq) {
    w.Key("method");
    w.Str(f.method);
  }
  if (f.ranked) {
    w.Key("ranked");
    w.Raw("[");
    for (size_t i = 0; i < f.ranked->size(); ++i) {
      if (i) w.Raw(",");
      w.Int((*f.ranked)[i]);
    }
    w.Raw("]");
  }
  if (seq && f.revised) {
    w.Key("revised");
    w.Bool(true);
  }
  w.Key("seq");
  w.Int(f.seq);
  w.Key("status");
  w.Str(f.status);
  if (seq) {
    w.Key("velocity");
    w.Float(f.velocity);
  }
  w.Close();
}

}  // namespace

std::string EncodeFramesTree(const std::vector<FrameAnswer>& frames) {
  OJson out = OJson::array();
  for (const auto& f : frames) out.push_back(FrameJson(f));
  return Dump(OJson{{"frames", out}});
}

std::string EncodeFrames(const std::vector<FrameAnswer>& frames) {
  FramesWriter w(frames.size());
  w.Raw("{\"frames\":[");
  for (size_t i = 0; i < frames.size(); ++i) {
    if (i) w.Raw(",");
    WriteFrame(frames[i], w);
  }
  w.Raw("]}");
  return w.Take();
}

Result<std::vector<FrameAnswer>> DecodeFrames(std::string_view body) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body));
  if (!j.contains("frames") || !j["frames"].is_array()) return Status::InvalidArgument("no 'frames' array");
  std::vector<FrameAnswer> out(j["frames"].size());
  for (size_t i = 0; i < out.size(); ++i) DELTAMAP_RETURN_IF_ERROR(FrameFromJson(j["frames"][i], &out[i]));
  return out;
}

}  // namespace deltamap::api::wire
