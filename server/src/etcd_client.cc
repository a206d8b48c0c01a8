// EtcdClient over Beast: one HTTP/1.1 POST per call, JSON in and out; keys
// and values are base64 on the wire, 64-bit numbers are decimal strings.
#include "etcd_client.h"

#include <cstring>
#include <nlohmann/json.hpp>

#include "http_call.h"

namespace deltamap::server {

using Json = nlohmann::json;

namespace {

constexpr char kB64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

std::string Base64(const std::string& in) {
  std::string out;
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = (static_cast<uint8_t>(in[i]) << 16) | (static_cast<uint8_t>(in[i + 1]) << 8) |
                       static_cast<uint8_t>(in[i + 2]);
    for (int s = 18; s >= 0; s -= 6) out.push_back(kB64[(v >> s) & 63]);
  }
  if (i < in.size()) {
    uint32_t v = static_cast<uint8_t>(in[i]) << 16;
    if (i + 1 < in.size()) v |= static_cast<uint8_t>(in[i + 1]) << 8;
    out.push_back(kB64[(v >> 18) & 63]);
    out.push_back(kB64[(v >> 12) & 63]);
    out.push_back(i + 1 < in.size() ? kB64[(v >> 6) & 63] : '=');
    out.push_back('=');
  }
  return out;
}

std::string Unbase64(const std::string& in) {
  std::string out;
  uint32_t v = 0;
  int bits = 0;
  for (char c : in) {
    const char* p = c ? std::strchr(kB64, c) : nullptr;
    if (!p) continue;  // '=' and anything else
    v = (v << 6) | static_cast<uint32_t>(p - kB64);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((v >> bits) & 0xff));
    }
  }
  return out;
}

// etcd writes int64 fields as strings; absent fields are zero.
int64_t Int(const Json& j, const char* name) {
  if (!j.is_object() || !j.contains(name)) return 0;
  const Json& v = j[name];
  if (v.is_number_integer()) return v.get<int64_t>();
  if (v.is_string()) {
    try {
      return std::stoll(v.get<std::string>());
    } catch (...) {
      return 0;
    }
  }
  return 0;
}

EtcdClient::Kv KvOf(const Json& j) {
  EtcdClient::Kv kv;
  kv.key = Unbase64(j.value("key", ""));
  kv.value = Unbase64(j.value("value", ""));
  kv.create_revision = Int(j, "create_revision");
  kv.mod_revision = Int(j, "mod_revision");
  kv.lease = Int(j, "lease");
  return kv;
}

Result<Json> Parse(const std::string& body) {
  Json j = Json::parse(body, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return Status::Unavailable("etcd answered something that is not JSON");
  if (j.contains("error")) {
    return Status::Unavailable("etcd: " +
                               (j["error"].is_string() ? j["error"].get<std::string>() : j["error"].dump()));
  }
  return j;
}

// The prefix's range end: the prefix with its last byte incremented.
std::string RangeEnd(std::string prefix) {
  while (!prefix.empty() && static_cast<uint8_t>(prefix.back()) == 0xff) prefix.pop_back();
  if (prefix.empty()) return std::string(1, '\0');
  prefix.back() = static_cast<char>(prefix.back() + 1);
  return prefix;
}

}  // namespace

struct EtcdClient::Impl {
  std::vector<std::pair<std::string, std::string>> endpoints;  // host, port
  size_t current = 0;
  double timeout_s = 2;

  Result<std::string> Post(const std::pair<std::string, std::string>& ep, const std::string& path,
                           const std::string& body) {
    DELTAMAP_ASSIGN_OR_RETURN(HttpCallReply r, HttpCall(ep.first, ep.second, "POST", path, body,
                                                        {{"Content-Type", "application/json"}}, timeout_s, 16 << 20));
    if (r.status != 200) {
      return Status::Unavailable("etcd at " + ep.first + ":" + ep.second + " answered " + std::to_string(r.status) +
                                 " to " + path + ": " + r.body.substr(0, 200));
    }
    return std::move(r.body);
  }
};

EtcdClient::EtcdClient() : impl_(std::make_unique<Impl>()) {}
EtcdClient::~EtcdClient() = default;

Result<std::unique_ptr<EtcdClient>> EtcdClient::Create(const std::vector<std::string>& endpoints, double timeout_s) {
  std::unique_ptr<EtcdClient> c(new EtcdClient());
  c->impl_->timeout_s = timeout_s;
  for (std::string u : endpoints) {
    const std::string given = u;
    if (u.rfind("http://", 0) == 0) u = u.substr(7);
    while (!u.empty() && u.back() == '/') u.pop_back();
    const size_t colon = u.rfind(':');
    if (u.empty() || colon == std::string::npos || colon == 0 || colon + 1 == u.size() ||
        u.find('/') != std::string::npos) {
      return Status::InvalidArgument("an etcd endpoint must be http://HOST:PORT, got '" + given + "'");
    }
    c->impl_->endpoints.emplace_back(u.substr(0, colon), u.substr(colon + 1));
  }
  if (c->impl_->endpoints.empty()) return Status::InvalidArgument("no etcd endpoint given");
  return c;
}

Result<std::string> EtcdClient::Call(const std::string& path, const std::string& body) {
  Status last;
  for (size_t tries = 0; tries < impl_->endpoints.size(); ++tries) {
    auto r = impl_->Post(impl_->endpoints[impl_->current], path, body);
    if (r.ok()) return r;
    last = r.status();
    impl_->current = (impl_->current + 1) % impl_->endpoints.size();
  }
  return last;
}

Result<int64_t> EtcdClient::Grant(int64_t ttl_s) {
  DELTAMAP_ASSIGN_OR_RETURN(std::string body, Call("/v3/lease/grant", Json{{"TTL", ttl_s}}.dump()));
  DELTAMAP_ASSIGN_OR_RETURN(Json j, Parse(body));
  const int64_t id = Int(j, "ID");
  if (id == 0) return Status::Unavailable("etcd granted no lease: " + body.substr(0, 200));
  return id;
}

Result<int64_t> EtcdClient::KeepAlive(int64_t lease) {
  DELTAMAP_ASSIGN_OR_RETURN(std::string body, Call("/v3/lease/keepalive", Json{{"ID", std::to_string(lease)}}.dump()));
  // A stream endpoint: one JSON object per line, the first is the answer.
  const size_t nl = body.find('\n');
  DELTAMAP_ASSIGN_OR_RETURN(Json j, Parse(nl == std::string::npos ? body : body.substr(0, nl)));
  return std::max<int64_t>(0, Int(j.contains("result") ? j["result"] : j, "TTL"));
}

Status EtcdClient::Revoke(int64_t lease) {
  DELTAMAP_ASSIGN_OR_RETURN(std::string body, Call("/v3/lease/revoke", Json{{"ID", std::to_string(lease)}}.dump()));
  return Parse(body).status();
}

Result<std::pair<bool, EtcdClient::Kv>> EtcdClient::CreateIfAbsent(const std::string& key, const std::string& value,
                                                                   int64_t lease) {
  const Json txn = {
      {"compare", {{{"target", "CREATE"}, {"key", Base64(key)}, {"createRevision", "0"}}}},
      {"success",
       {{{"requestPut", {{"key", Base64(key)}, {"value", Base64(value)}, {"lease", std::to_string(lease)}}}}}},
      {"failure", {{{"requestRange", {{"key", Base64(key)}}}}}},
  };
  DELTAMAP_ASSIGN_OR_RETURN(std::string body, Call("/v3/kv/txn", txn.dump()));
  DELTAMAP_ASSIGN_OR_RETURN(Json j, Parse(body));
  const bool won = j.value("succeeded", false);
  if (won) {
    Kv kv{key, value, Int(j["header"], "revision"), Int(j["header"], "revision"), lease};
    return std::make_pair(true, kv);
  }
  for (const Json& r : j.value("responses", Json::array())) {
    const Json& rr = r.contains("response_range") ? r["response_range"] : Json::object();
    for (const Json& kv : rr.value("kvs", Json::array())) return std::make_pair(false, KvOf(kv));
  }
  return Status::Unavailable("etcd's transaction on '" + key + "' neither created it nor found it");
}

Result<std::optional<EtcdClient::Kv>> EtcdClient::Get(const std::string& key) {
  DELTAMAP_ASSIGN_OR_RETURN(std::string body, Call("/v3/kv/range", Json{{"key", Base64(key)}}.dump()));
  DELTAMAP_ASSIGN_OR_RETURN(Json j, Parse(body));
  for (const Json& kv : j.value("kvs", Json::array())) return std::optional<Kv>(KvOf(kv));
  return std::optional<Kv>();
}

Result<std::vector<EtcdClient::Kv>> EtcdClient::Prefix(const std::string& prefix) {
  DELTAMAP_ASSIGN_OR_RETURN(std::string body,
                            Call("/v3/kv/range", Json{{"key", Base64(prefix)}, {"range_end", Base64(RangeEnd(prefix))}}.dump()));
  DELTAMAP_ASSIGN_OR_RETURN(Json j, Parse(body));
  std::vector<Kv> out;
  for (const Json& kv : j.value("kvs", Json::array())) out.push_back(KvOf(kv));
  return out;
}

Status EtcdClient::Put(const std::string& key, const std::string& value, int64_t lease) {
  Json req = {{"key", Base64(key)}, {"value", Base64(value)}};
  if (lease) req["lease"] = std::to_string(lease);
  DELTAMAP_ASSIGN_OR_RETURN(std::string body, Call("/v3/kv/put", req.dump()));
  return Parse(body).status();
}

Status EtcdClient::DeleteIfCreatedAt(const std::string& key, int64_t create_revision) {
  const Json txn = {
      {"compare",
       {{{"target", "CREATE"}, {"key", Base64(key)}, {"createRevision", std::to_string(create_revision)}}}},
      {"success", {{{"requestDeleteRange", {{"key", Base64(key)}}}}}},
  };
  DELTAMAP_ASSIGN_OR_RETURN(std::string body, Call("/v3/kv/txn", txn.dump()));
  return Parse(body).status();
}

}  // namespace deltamap::server
