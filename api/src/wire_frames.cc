// The wire codec of frame answers ({"frames": [...]} of a session batch and
// of a batch match, and a session's trace). Every key is spelled once, in
// the table `key`; one visitor (VisitFrame) walks an answer's fields in the
// order the JSON tree sorts them, and drives both the direct writer
// (EncodeFrames) and the tree it is held to (EncodeFramesTree); the decoder
// reads the same keys.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>

#include "deltamap/api/wire.h"
#include "wire_json.h"

namespace deltamap::api::wire {
namespace key {
constexpr char kAccepted[] = "accepted", kCentre[] = "centre", kConfidence[] = "confidence",
               kCurrentFrame[] = "current_frame_estimate", kFrame[] = "frame", kMatch[] = "match",
               kMethod[] = "method", kPosition[] = "position", kRanked[] = "ranked", kRatio[] = "ratio",
               kReason[] = "reason", kRevised[] = "revised", kScore[] = "score", kSeq[] = "seq",
               kSingleFrameScore[] = "single_frame_score", kStatus[] = "status", kTraverse[] = "traverse",
               kVelocity[] = "velocity";
}  // namespace key
namespace {

// A frame's fields in std::map order (the order the tree prints them), to
// any sink with Key/Int/Float/Str/Bool/Null, BeginObject/EndObject and
// BeginArray/EndArray.
template <typename Sink>
void VisitMatch(const FrameAnswer& f, Sink& s) {
  s.BeginObject();
  s.Key(key::kFrame), s.Int(f.frame);
  s.Key(key::kPosition);
  if (f.has_position) {
    s.BeginArray(), s.Float(f.x), s.Float(f.y), s.EndArray();
  } else {
    s.Null();
  }
  s.Key(key::kRatio), s.Float(f.ratio);
  s.Key(key::kScore), s.Float(f.score);
  s.Key(key::kSingleFrameScore), s.Float(f.single_frame_score);
  s.Key(key::kTraverse), s.Str(f.traverse_name);
  s.EndObject();
}

template <typename Sink>
void VisitFrame(const FrameAnswer& f, Sink& s) {
  const bool seq = f.method.has_value();
  s.BeginObject();
  if (seq) s.Key(key::kAccepted), s.Bool(f.accepted);
  s.Key(key::kCentre), s.Int(f.centre);
  if (seq) s.Key(key::kConfidence), s.Float(f.confidence);
  s.Key(key::kCurrentFrame);
  f.has_match ? s.Int(f.current_frame_estimate) : s.Null();
  s.Key(key::kMatch);
  f.has_match ? VisitMatch(f, s) : s.Null();
  if (seq) s.Key(key::kMethod), s.Str(SequenceMethodName(*f.method));
  if (f.ranked) {
    s.Key(key::kRanked), s.BeginArray();
    for (int64_t r : *f.ranked) s.Int(r);
    s.EndArray();
  }
  if (!f.reason.empty()) s.Key(key::kReason), s.Str(f.reason);
  if (seq && f.revised) s.Key(key::kRevised), s.Bool(true);
  s.Key(key::kSeq), s.Int(f.seq);
  s.Key(key::kStatus), s.Str(FrameStatusName(f.status));
  if (seq) s.Key(key::kVelocity), s.Float(f.velocity);
  s.EndObject();
}

// The direct writer: the bytes Dump() gives for the tree (floats through
// nlohmann's own shortest float32 formatting, non-finite as null), without
// building one (test WireTest.TheFramesWriterGivesTheBytesOfTheJsonTree).
class TextSink {
 public:
  explicit TextSink(size_t frames) { out_.reserve(16 + frames * 320); }
  void BeginObject() { Open('{'); }
  void EndObject() { Close('}'); }
  void BeginArray() { Open('['); }
  void EndArray() { Close(']'); }
  void Key(std::string_view k) {
    Comma();
    out_.push_back('"');
    out_.append(k);
    out_.append("\":");
    after_key_ = true;
  }
  void Str(std::string_view v) {
    Comma();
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
    Comma();
    char buf[24];
    out_.append(buf, std::to_chars(buf, buf + sizeof(buf), v).ptr);
  }
  void Float(double v) {
    Comma();
    const float f = static_cast<float>(v);
    if (!std::isfinite(f)) {
      out_.append("null");
      return;
    }
    char buf[64];
    out_.append(buf, nlohmann::detail::to_chars(buf, buf + sizeof(buf), f));
  }
  void Bool(bool v) { Comma(), out_.append(v ? "true" : "false"); }
  void Null() { Comma(), out_.append("null"); }
  std::string Take() { return std::move(out_); }

 private:
  // A value or key after another in the same object or array takes a comma;
  // a value right after its key does not.
  void Comma() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (!first_) out_.push_back(',');
    first_ = false;
  }
  void Open(char c) {
    Comma();
    out_.push_back(c);
    first_ = true;
  }
  void Close(char c) {
    out_.push_back(c);
    first_ = false;
  }
  std::string out_;
  bool first_ = true, after_key_ = false;
};

// The reference: the same visit building nlohmann's tree.
class TreeSink {
 public:
  void BeginObject() { Push(OJson::object()); }
  void BeginArray() { Push(OJson::array()); }
  void EndObject() { Pop(); }
  void EndArray() { Pop(); }
  void Key(const char* k) { key_ = k; }
  void Str(std::string_view v) { Put(OJson(std::string(v))); }
  template <typename T>
  void Int(T v) {
    Put(OJson(v));
  }
  void Float(double v) { Put(OJson(static_cast<float>(v))); }
  void Bool(bool v) { Put(OJson(v)); }
  void Null() { Put(OJson()); }
  OJson Take() { return std::move(done_); }

 private:
  void Put(OJson v) {
    OJson& top = stack_.back();
    if (top.is_array()) {
      top.push_back(std::move(v));
    } else {
      top[key_] = std::move(v);
    }
  }
  void Push(OJson v) {
    if (!stack_.empty() && stack_.back().is_object()) keys_.push_back(key_);
    stack_.push_back(std::move(v));
  }
  void Pop() {
    OJson v = std::move(stack_.back());
    stack_.pop_back();
    if (stack_.empty()) {
      done_ = std::move(v);
      return;
    }
    if (stack_.back().is_object()) key_ = keys_.back(), keys_.pop_back();
    Put(std::move(v));
  }
  std::vector<OJson> stack_;
  std::vector<std::string> keys_;  // the key each open object or array goes under
  std::string key_;
  OJson done_;
};

Status MatchFromJson(const Json& m, FrameAnswer* f) {
  if (!m.is_object()) return Status::InvalidArgument("'match' must be an object or null");
  f->has_match = true;
  DELTAMAP_RETURN_IF_ERROR(ReadString(m, key::kTraverse, &f->traverse_name));
  DELTAMAP_RETURN_IF_ERROR(ReadInt(m, key::kFrame, -1, std::numeric_limits<int64_t>::max(), &f->frame));
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(m, key::kScore, &f->score));
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(m, key::kSingleFrameScore, &f->single_frame_score));
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(m, key::kRatio, &f->ratio));
  const auto pos = m.find(key::kPosition);
  if (pos != m.end() && pos->is_array() && pos->size() == 2 && (*pos)[0].is_number() && (*pos)[1].is_number()) {
    f->has_position = true;
    f->x = (*pos)[0].get<double>();
    f->y = (*pos)[1].get<double>();
  }
  return Status::Ok();
}

Status SequenceFieldsFromJson(const Json& j, FrameAnswer* f) {
  if (!j.contains(key::kMethod)) return Status::Ok();
  std::string method;
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, key::kMethod, &method));
  DELTAMAP_ASSIGN_OR_RETURN(f->method, ParseSequenceMethod(method));
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(j, key::kConfidence, &f->confidence));
  DELTAMAP_RETURN_IF_ERROR(ReadBool(j, key::kAccepted, &f->accepted));
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(j, key::kVelocity, &f->velocity));
  return ReadBool(j, key::kRevised, &f->revised);
}

Status FrameFromJson(const Json& j, FrameAnswer* f) {
  if (!j.is_object()) return Status::InvalidArgument("a frame must be an object");
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max();
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, key::kSeq, &f->seq));
  std::string status = FrameStatusName(f->status);
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, key::kStatus, &status));
  DELTAMAP_ASSIGN_OR_RETURN(f->status, ParseFrameStatus(status));
  DELTAMAP_RETURN_IF_ERROR(ReadInt(j, key::kCentre, -1, kMax, &f->centre));
  if (j.contains(key::kMatch) && !j[key::kMatch].is_null()) DELTAMAP_RETURN_IF_ERROR(MatchFromJson(j[key::kMatch], f));
  if (j.contains(key::kCurrentFrame) && !j[key::kCurrentFrame].is_null()) {
    DELTAMAP_RETURN_IF_ERROR(ReadInt(j, key::kCurrentFrame, -1, kMax, &f->current_frame_estimate));
  }
  DELTAMAP_RETURN_IF_ERROR(SequenceFieldsFromJson(j, f));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, key::kReason, &f->reason));
  if (j.contains(key::kRanked)) {
    if (!j[key::kRanked].is_array()) return Status::InvalidArgument("'ranked' must be an array");
    f->ranked.emplace();
    for (const Json& x : j[key::kRanked]) {
      if (!x.is_number_integer()) return Status::InvalidArgument("'ranked' must hold integers");
      f->ranked->push_back(x.get<int64_t>());
    }
  }
  return Status::Ok();
}

}  // namespace

std::string EncodeFramesTree(const std::vector<FrameAnswer>& frames) {
  OJson out = OJson::array();
  for (const auto& f : frames) {
    TreeSink t;
    VisitFrame(f, t);
    out.push_back(t.Take());
  }
  return Dump(OJson{{"frames", out}});
}

std::string EncodeFrames(const std::vector<FrameAnswer>& frames) {
  TextSink w(frames.size());
  w.BeginObject();
  w.Key("frames");
  w.BeginArray();
  for (const FrameAnswer& f : frames) VisitFrame(f, w);
  w.EndArray();
  w.EndObject();
  return w.Take();
}

Result<std::vector<FrameAnswer>> DecodeFrames(std::string_view body) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body));
  if (!j.contains("frames") || !j["frames"].is_array()) return Status::InvalidArgument("no 'frames' array");
  std::vector<FrameAnswer> out(j["frames"].size());
  for (size_t i = 0; i < out.size(); ++i) DELTAMAP_RETURN_IF_ERROR(FrameFromJson(j["frames"][i], &out[i]));
  return out;
}

// A trace point: the answer's place as indices (traverse: into the map's
// traverses, -1 without a match), for a console to draw.
std::string EncodeTrace(const SessionInfo& s, const std::vector<FrameAnswer>& trace) {
  OJson points = OJson::array();
  for (const FrameAnswer& t : trace) {
    points.push_back({{key::kSeq, t.seq},
                      {key::kCentre, t.centre},
                      {key::kTraverse, t.has_match ? t.traverse : -1},
                      {key::kFrame, t.has_match ? t.frame : -1},
                      {key::kStatus, FrameStatusName(t.status)},
                      {key::kConfidence, t.confidence},
                      {key::kAccepted, t.accepted},
                      {key::kRevised, t.revised}});
  }
  return Dump(OJson{{"session_id", s.id}, {"map", s.map}, {"next_seq", s.next_seq}, {"trace", points}});
}

}  // namespace deltamap::api::wire
