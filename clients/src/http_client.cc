#include "deltamap/clients/http_client.h"

#include "deltamap/api/wire.h"

#include <utility>  // before Asio: Boost 1.74 awaitable.hpp uses std::exchange

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <chrono>

namespace deltamap::clients {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

struct HttpClient::Impl {
  std::string host, port, key;
  std::string base_host, base_port;  // base_url's; host and port may be a writer a 409 named
  double timeout_s = 300;
  net::io_context ioc;
  std::unique_ptr<beast::tcp_stream> stream;
  beast::flat_buffer buf;

  Status Connect() {
    try {
      tcp::resolver resolver(ioc);
      auto results = resolver.resolve(host, port);
      stream = std::make_unique<beast::tcp_stream>(ioc);
      stream->expires_after(std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000)));
      stream->connect(results);
      buf.clear();
      return Status::Ok();
    } catch (const std::exception& e) {
      stream.reset();
      return Status::Unavailable("cannot connect to http://" + host + ":" + port + ": " + e.what());
    }
  }
};

Result<std::unique_ptr<HttpClient>> HttpClient::Create(const std::string& base_url, std::string api_key,
                                                       double timeout_s) {
  std::string u = base_url;
  if (u.rfind("https://", 0) == 0)
    return Status::InvalidArgument("https is not supported; use http:// (behind a TLS proxy)");
  if (u.rfind("http://", 0) == 0) u = u.substr(7);
  while (!u.empty() && u.back() == '/') u.pop_back();
  if (u.find('/') != std::string::npos)
    return Status::InvalidArgument("server URL must be http://HOST:PORT, got '" + base_url + "'");
  const size_t colon = u.rfind(':');
  std::unique_ptr<HttpClient> c(new HttpClient());
  c->impl_ = std::make_unique<Impl>();
  c->impl_->host = colon == std::string::npos ? u : u.substr(0, colon);
  c->impl_->port = colon == std::string::npos ? "80" : u.substr(colon + 1);
  if (c->impl_->host.empty()) return Status::InvalidArgument("server URL has no host: '" + base_url + "'");
  c->impl_->base_host = c->impl_->host;
  c->impl_->base_port = c->impl_->port;
  c->impl_->key = std::move(api_key);
  c->impl_->timeout_s = timeout_s;
  c->base_url_ = "http://" + c->impl_->host + ":" + c->impl_->port;
  return c;
}

HttpClient::~HttpClient() = default;

std::string HttpClient::current_url() const { return "http://" + impl_->host + ":" + impl_->port; }

Result<HttpReply> HttpClient::Request(const std::string& method, const std::string& target, const std::string& body,
                                      const std::string& content_type, const Headers& headers) {
  for (int hop = 0;; ++hop) {
    auto r = RequestHere(method, target, body, content_type, headers);
    answered_once_ |= r.ok();
    Impl& I = *impl_;
    if (!r.ok() && (I.host != I.base_host || I.port != I.base_port)) {
      I.stream.reset();  // the writer it followed is gone: back to the base for the next request
      I.host = I.base_host;
      I.port = I.base_port;
      return r;
    }
    if (!r.ok() || r->status != 409 || r->writer.empty() || hop >= 2) return r;
    const size_t colon = r->writer.rfind(':');
    if (colon == std::string::npos || r->writer == I.host + ":" + I.port) return r;
    I.stream.reset();
    I.host = r->writer.substr(0, colon);
    I.port = r->writer.substr(colon + 1);
  }
}

Result<HttpReply> HttpClient::RequestHere(const std::string& method, const std::string& target,
                                          const std::string& body, const std::string& content_type,
                                          const Headers& headers) {
  Impl& I = *impl_;
  // One transparent reconnect: a keep-alive connection the server closed
  // while idle fails on first use.
  for (int attempt = 0; attempt < 2; ++attempt) {
    const bool fresh = !I.stream;
    if (fresh) DELTAMAP_RETURN_IF_ERROR(I.Connect());
    try {
      http::request<http::string_body> req{http::string_to_verb(method), target, 11};
      req.set(http::field::host, I.host);
      req.set(http::field::user_agent, "deltamap-cli");
      if (!I.key.empty()) req.set(http::field::authorization, "Bearer " + I.key);
      if (!content_type.empty()) req.set(http::field::content_type, content_type);
      for (const auto& [k, v] : headers) req.set(k, v);
      req.keep_alive(true);
      req.body() = body;
      req.prepare_payload();
      I.stream->expires_after(std::chrono::milliseconds(static_cast<int64_t>(I.timeout_s * 1000)));
      http::write(*I.stream, req);
      http::response_parser<http::string_body> parser;
      parser.body_limit(std::numeric_limits<uint64_t>::max());
      http::read(*I.stream, I.buf, parser);
      auto& res = parser.get();
      HttpReply r;
      r.status = static_cast<int>(res.result_int());
      r.body = std::move(res.body());
      r.content_type = std::string(res[http::field::content_type]);
      r.request_id = std::string(res["X-Request-Id"]);
      r.retry_after = std::string(res[http::field::retry_after]);
      r.writer = std::string(res["X-Deltamap-Writer"]);
      if (!res.keep_alive()) I.stream.reset();
      return r;
    } catch (const std::exception& e) {
      I.stream.reset();
      if (fresh || attempt == 1)
        return Status::Unavailable(method + " " + current_url() + target + " failed: " + e.what());
    }
  }
  return Status::Unavailable("unreachable");
}

std::string ReplyError(const HttpReply& r) {
  const auto e = api::wire::DecodeError(r.body);
  std::string msg = e.ok() ? e->message : "";
  if (msg.empty()) msg = r.body.substr(0, 300);
  return "HTTP " + std::to_string(r.status) + ": " + msg;
}

Status ReplyStatus(const HttpReply& r) {
  if (r.status / 100 == 2) return Status::Ok();
  const StatusCode code = r.status == 404       ? StatusCode::kNotFound
                          : r.status == 409     ? StatusCode::kFailedPrecondition
                          : r.status == 401     ? StatusCode::kUnauthenticated
                          : r.status == 403     ? StatusCode::kPermissionDenied
                          : r.status / 100 == 4 ? StatusCode::kInvalidArgument
                                                : StatusCode::kUnavailable;
  return Status(code, ReplyError(r));
}

}  // namespace deltamap::clients
