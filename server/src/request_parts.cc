#include "request_parts.h"

#include <cmath>
#include <cstdio>
#include <random>

#include "deltamap/server/ui.h"

namespace deltamap::server {
namespace {

// A query key or value with its %XX escapes and '+' decoded.
std::string QueryDecode(const std::string& s) {
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out.push_back(static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16)));
      i += 2;
    } else {
      out.push_back(s[i] == '+' ? ' ' : s[i]);
    }
  }
  return out;
}

}  // namespace

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

void SplitTarget(const std::string& target, std::string* path, std::map<std::string, std::string>* query) {
  const size_t q = target.find('?');
  // The path stays raw: the router splits it, then decodes each segment once,
  // so an escaped '/' (%2F) stays inside its segment.
  *path = target.substr(0, q);
  if (q == std::string::npos) return;
  const std::string qs = target.substr(q + 1);
  size_t i = 0;
  while (i <= qs.size()) {
    size_t e = qs.find('&', i);
    if (e == std::string::npos) e = qs.size();
    const std::string kv = qs.substr(i, e - i);
    if (!kv.empty()) {
      const size_t eq = kv.find('=');
      (*query)[QueryDecode(kv.substr(0, eq))] = eq == std::string::npos ? "" : QueryDecode(kv.substr(eq + 1));
    }
    i = e + 1;
  }
}

std::string NewRequestId() {
  static thread_local std::mt19937_64 rng(std::random_device{}());
  char buf[33];
  std::snprintf(buf, sizeof(buf), "%016llx%016llx", static_cast<unsigned long long>(rng()),
                static_cast<unsigned long long>(rng()));
  return buf;
}

bool IsPrintableId(const std::string& id) {
  return !id.empty() && id.size() <= 128 &&
         std::all_of(id.begin(), id.end(), [](char ch) { return ch > ' ' && ch < 0x7f && ch != '"'; });
}

double NowS() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

api::HttpResponse UiResponse(const std::string& path, const std::string& request_id) {
  api::HttpResponse r;
  if (path == "/ui") {
    r.status = 308;
    r.content_type = "text/plain";
    r.headers = {{"Location", "/ui/"}};
    return r;
  }
  const UiAsset* a = FindUiAsset(path);
  if (!a) return api::ErrorResponse(Status::NotFound("the console has no file '" + path + "'"), request_id);
  r.content_type = std::string(a->content_type);
  r.body = std::string(a->body);
  r.headers = {{"Cache-Control", "no-cache"},
               {"X-Content-Type-Options", "nosniff"},
               {"Referrer-Policy", "no-referrer"},
               {"Content-Security-Policy",
                "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
                "frame-ancestors 'none'"}};
  return r;
}

api::HttpResponse HeavyRefusal(WorkPool::Admission a, const api::WorkEstimate& est, const ServerOptions& opts,
                               uint64_t admitted_bytes, double wait_s, const std::string& request_id) {
    const std::string what = std::to_string(est.frames) + " frames x " + std::to_string(est.candidates) +
                             " candidates on " + std::to_string(est.map_rows) + " rows, an estimated peak of " +
                             std::to_string(est.peak_bytes) + " bytes";
    if (a == WorkPool::Admission::kNeverFits) {
      return api::ErrorResponse(
          Status::ResourceExhausted(what + ", exceeds the work memory budget of " +
                                    std::to_string(opts.heavy_memory_bytes) +
                                    " bytes (--work-memory); send fewer frames or candidates"),
          request_id, 413);
    }
    api::HttpResponse r = api::ErrorResponse(
        Status::ResourceExhausted(a == WorkPool::Admission::kQueueFull
                                      ? "the work queue is full (" + std::to_string(opts.heavy_queue) +
                                            " waiting, --work-queue); retry after the Retry-After seconds"
                                      : what + ", does not fit the work memory budget now (" +
                                            std::to_string(admitted_bytes) + " of " +
                                            std::to_string(opts.heavy_memory_bytes) +
                                            " bytes held); retry after the Retry-After seconds"),
        request_id, 429);
    r.headers.emplace_back("Retry-After", std::to_string(static_cast<long>(std::ceil(wait_s))));
  return r;
}

}  // namespace deltamap::server
