// The only translation unit that includes Boost.Beast.
#include "deltamap/server/http_server.h"

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <chrono>
#include <functional>
#include <future>
#include <limits>
#include <optional>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "deltamap/server/metrics.h"
#include "deltamap/server/ui.h"
#include "address_ledger.h"
#include "request_parts.h"
#include "work_pool.h"

namespace deltamap::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {

// Largest read of a request body per recvmsg (the connection's buffer grows
// to this once it receives a body at least this large).
constexpr std::uint64_t kBodyReadBytes = 64 * 1024;

// The server's shared state, seen by every connection.
struct ServerCore {
  api::RestApi& api;
  Metrics* metrics;
  ServerOptions opts;
  net::io_context ioc;
  std::optional<net::executor_work_guard<net::io_context::executor_type>> guard;
  std::unique_ptr<net::thread_pool> workers;
  std::unique_ptr<WorkPool> heavy;
  StopRegistry stops;  // of heavy work admitted and not yet answered
  tcp::acceptor acceptor;
  std::vector<std::thread> threads;
  std::atomic<size_t> in_flight{0};
  std::atomic<size_t> connections{0};
  std::optional<net::steady_timer> accept_backoff;
  std::atomic<bool> closing{false};
  AddressLedger preauth;  // unfinished headers per client address
  uint16_t port = 0;
  bool started = false;

  ServerCore(api::RestApi& a, Metrics* m, ServerOptions o)
      : api(a),
        metrics(m),
        opts(std::move(o)),
        ioc(std::max(1, opts.io_threads)),
        acceptor(net::make_strand(ioc)),
        preauth(opts.max_preauth_bytes_per_address) {}

  void Log(const std::string& line) {
    if (opts.log_line)
      opts.log_line(line);
    else
      std::fprintf(stdout, "%s\n", line.c_str()), std::fflush(stdout);
  }
  void Accept();
};

class Conn : public std::enable_shared_from_this<Conn> {
 public:
  Conn(tcp::socket s, ServerCore& srv)
      : stream_(std::move(s)), buf_(srv.opts.max_header_bytes + kBodyReadBytes), srv_(srv) {
    ++srv_.connections;
    beast::error_code ec;
    const auto peer = stream_.socket().remote_endpoint(ec);
    if (!ec) address_ = peer.address().to_string();
  }
  ~Conn() {
    srv_.preauth.Release(address_, &preauth_held_);
    --srv_.connections;
  }
  // Over the connection cap: a 503 at once, then close.
  void Reject() {
    keep_alive_ = false;
    start_ = NowS();
    request_id_ = NewRequestId();
    net::dispatch(stream_.get_executor(), [self = shared_from_this()] {
      self->Reply(
          self->Error(503, Status::Unavailable("too many connections (" +
                                               std::to_string(self->srv_.opts.max_connections) + "); retry later")));
    });
  }
  void Run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&Conn::ReadHeader, shared_from_this()));
  }

 private:
  using Clock = std::chrono::duration<double>;
  using TimePoint = std::chrono::steady_clock::time_point;

  static TimePoint After(double seconds) {
    return std::chrono::steady_clock::now() +
           std::chrono::duration_cast<std::chrono::steady_clock::duration>(Clock(seconds));
  }

  // The peer closed, reset, or sent nothing in time: nobody to answer.
  static bool PeerLeft(const beast::error_code& ec) {
    return ec == http::error::end_of_stream || ec == net::error::eof || ec == beast::error::timeout ||
           ec == net::error::connection_reset || ec == net::error::operation_aborted ||
           ec == http::error::partial_message;
  }

  void ReadHeader() {
    head_ = false;
    header_.emplace();
    header_->header_limit(static_cast<std::uint32_t>(srv_.opts.max_header_bytes));
    // The route's own limit is applied in OnHeader; Beast's default (1 MiB)
    // would reject a large Content-Length while parsing the header, silently.
    // (Not boost::none: Beast 1.74 compares `len > optional`, which is true
    // for an empty optional.)
    header_->body_limit(std::numeric_limits<std::uint64_t>::max());
    // One deadline for the whole header, however it trickles in.
    stream_.expires_after(
        std::chrono::duration_cast<std::chrono::steady_clock::duration>(Clock(srv_.opts.read_timeout_s)));
    if (buf_.size()) return OnHeaderPiece({});  // a pipelined request is already in the buffer
    ReadHeaderPiece();
  }

  // The header is read one recv at a time and parsed here (Beast's own
  // reads loop until a whole header is in), so that what an unfinished
  // header holds is charged to its client address after every piece.
  void ReadHeaderPiece() {
    if (!buf_.size()) buf_.shrink_to_fit();  // an idle kept-alive connection holds no buffer
    const size_t room = std::min<size_t>(buf_.max_size() - buf_.size(), 8192);
    stream_.async_read_some(buf_.prepare(room), [self = shared_from_this()](beast::error_code ec, std::size_t n) {
      self->buf_.commit(n);
      self->OnHeaderPiece(ec);
    });
  }

  void OnHeaderPiece(beast::error_code read_ec) {
    beast::error_code ec;
    if (buf_.size()) {
      buf_.consume(header_->put(buf_.data(), ec));
    } else {
      ec = http::error::need_more;
    }
    if (ec == http::error::need_more) {
      if (read_ec) {  // closed, reset or timed out before the header was whole
        srv_.preauth.Release(address_, &preauth_held_);
        return Close();
      }
      if (!srv_.preauth.Hold(address_, &preauth_held_, buf_.size())) {
        srv_.preauth.Release(address_, &preauth_held_);
        keep_alive_ = false;
        start_ = NowS();
        request_id_ = NewRequestId();
        api::HttpResponse r = Error(429, Status::ResourceExhausted(
                                             "unfinished request headers from " + address_ + " exceed " +
                                             std::to_string(srv_.preauth.cap()) + " bytes; finish or close them"));
        r.headers.emplace_back("Retry-After", "1");
        return Reply(std::move(r));
      }
      return ReadHeaderPiece();
    }
    srv_.preauth.Release(address_, &preauth_held_);
    OnHeader(ec, 0);
  }

  void OnHeader(beast::error_code ec, std::size_t) {
    if (ec == http::error::header_limit) {
      keep_alive_ = false;
      return Reply(Error(431, Status::ResourceExhausted("request header exceeds " +
                                                        std::to_string(srv_.opts.max_header_bytes) + " bytes")));
    }
    if (PeerLeft(ec)) return Close();
    if (ec) {  // malformed framing: say so before closing
      srv_.Log(nlohmann::json{{"level", "warn"}, {"msg", "bad request header"}, {"detail", ec.message()}}.dump(
          -1, ' ', false, nlohmann::json::error_handler_t::replace));
      keep_alive_ = false;
      start_ = NowS();
      request_id_ = NewRequestId();
      return Reply(Error(400, Status::InvalidArgument("malformed HTTP request: " + ec.message())));
    }
    start_ = NowS();
    request_deadline_ = After(srv_.opts.request_timeout_s);
    const auto& h = header_->get();
    method_ = std::string(h.method_string());
    head_ = method_ == "HEAD";  // answered as GET without the body
    target_ = std::string(h.target());
    request_id_ = std::string(h["X-Request-Id"]);
    if (!IsPrintableId(request_id_)) request_id_ = NewRequestId();
    keep_alive_ = h.keep_alive();
    // The request as the API sees it, built once from the header (the body
    // joins it in OnBody). HEAD is routed as GET.
    req_ = api::HttpRequest{};
    req_.method = head_ ? "GET" : method_;
    SplitTarget(target_, &req_.path, &req_.query);
    for (const auto& f : h) req_.headers[Lower(std::string(f.name_string()))] = std::string(f.value());
    req_.request_id = request_id_;
    // Route, key and follower checks on the header: a request that will be
    // refused never has its body read (nor gets 100 Continue). With a body
    // still to come the connection closes after the answer; without one it
    // stays open.
    if (auto refused = Admit()) {
      keep_alive_ = keep_alive_ && header_->is_done();
      return Reply(std::move(*refused));
    }
    const std::string& path = req_.path;
    const size_t limit = srv_.api.BodyLimit(method_, path);
    const auto cl = header_->content_length();
    if (cl && *cl > limit) {  // refuse before reading a byte of the body
      keep_alive_ = false;
      return Reply(
          Error(413, Status::ResourceExhausted("body of " + std::to_string(*cl) + " bytes exceeds the limit of " +
                                               std::to_string(limit) + " bytes for " + method_ + " " + path)));
    }
    body_.emplace(std::move(*header_));
    body_->body_limit(limit);
    extension_bytes_ = 0;
    body_->on_chunk_header(on_chunk_);
    ArmDeadline();
    if (beast::iequals(body_->get()[http::field::expect], "100-continue")) {
      auto cont = std::make_shared<http::response<http::empty_body>>(http::status::continue_, 11);
      stream_.expires_after(
          std::chrono::duration_cast<std::chrono::steady_clock::duration>(Clock(srv_.opts.write_timeout_s)));
      http::async_write(stream_, *cont, [self = shared_from_this(), cont](beast::error_code e, std::size_t) {
        if (e) return self->Close();
        self->ReadBody();
      });
      return;
    }
    ReadBody();
  }

  // The body is read piece by piece; each piece must come within the read
  // timeout (a stall) and all of it before the request's deadline.
  void ReadBody() {
    if (body_->is_done()) {  // no body (or all of it came with the header)
      return net::dispatch(stream_.get_executor(), [self = shared_from_this()] { self->OnBody({}, 0); });
    }
    // Beast reads at most the buffer's free capacity (at least 512 bytes)
    // per call, and the parser moves each piece into the body, so a buffer
    // sized for the header would read a 160 KB batch in ~330 recvmsg calls.
    // Up to 64 KiB per read instead (kept for the connection's next bodies).
    const auto cl = body_->content_length();
    buf_.reserve(static_cast<size_t>(std::min<std::uint64_t>(cl ? *cl : 0, kBodyReadBytes)));
    stream_.expires_after(
        std::chrono::duration_cast<std::chrono::steady_clock::duration>(Clock(srv_.opts.read_timeout_s)));
    http::async_read_some(stream_, buf_, *body_, beast::bind_front_handler(&Conn::OnBodyPiece, shared_from_this()));
  }

  void OnBodyPiece(beast::error_code ec, std::size_t n) {
    if (!ec && !body_->is_done()) return ReadBody();
    OnBody(ec, n);
  }

  // The request's deadline: at it, the body's read is cancelled (the stream's
  // own timer would close the socket, leaving no way to say 408).
  void ArmDeadline() {
    deadline_hit_ = false;
    reading_body_ = true;
    deadline_.expires_at(request_deadline_);
    deadline_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (ec || !self->reading_body_) return;  // the body came in time
      self->deadline_hit_ = true;
      beast::error_code ignored;
      self->stream_.socket().cancel(ignored);
    });
  }

  void OnBody(beast::error_code ec, std::size_t) {
    reading_body_ = false;
    deadline_.cancel();
    if (ec == http::error::body_limit) {
      keep_alive_ = false;
      return Reply(Error(413, Status::ResourceExhausted("body exceeds the limit for " + method_ + " " + target_)));
    }
    if (ec == http::error::buffer_overflow) {  // a chunk-size line or trailer longer than the buffer
      keep_alive_ = false;
      return Reply(Error(400, Status::InvalidArgument("a chunk line or trailer exceeds " +
                                                      std::to_string(buf_.max_size()) + " bytes")));
    }
    if (ec == http::error::bad_chunk_extension && extension_bytes_ > srv_.opts.max_chunk_extension_bytes) {
      keep_alive_ = false;
      return Reply(Error(400, Status::InvalidArgument("chunk extensions of more than " +
                                                      std::to_string(srv_.opts.max_chunk_extension_bytes) +
                                                      " bytes per request are refused")));
    }
    if (deadline_hit_ && ec == net::error::operation_aborted) {
      keep_alive_ = false;
      return Reply(Error(408, Status::InvalidArgument("the request did not arrive within " +
                                                      std::to_string(static_cast<int>(srv_.opts.request_timeout_s)) +
                                                      " s (--request-timeout)")));
    }
    if (ec) {
      srv_.Log(nlohmann::json{{"level", "warn"}, {"msg", "bad request body"}, {"detail", ec.message()}}.dump(
          -1, ' ', false, nlohmann::json::error_handler_t::replace));
      if (PeerLeft(ec)) return Close();
      keep_alive_ = false;
      return Reply(Error(400, Status::InvalidArgument("malformed HTTP request body: " + ec.message())));
    }
    auto msg = body_->release();
    api::HttpRequest req = std::move(req_);
    req.body = std::move(msg.body());
    bytes_in_ = req.body.size();
    api::Lane lane = api::Lane::kInteractive;
    route_ = api::RestApi::RouteOf(req.method, req.path, &lane);
    ++srv_.in_flight;
    if (req.method == "GET" && req.path == "/metrics" && srv_.metrics) {
      if (!srv_.opts.metrics_key.empty()) {
        if (!api::KeyEquals(api::BearerKey(req), srv_.opts.metrics_key)) {
          return Reply(api::ErrorResponse(
              Status::Unauthenticated("/metrics needs 'Authorization: Bearer <metrics key>'"), request_id_));
        }
      }
      api::HttpResponse r;
      r.content_type = "text/plain; version=0.0.4; charset=utf-8";
      r.body = srv_.metrics->Serialize();
      return Reply(std::move(r));
    }
    if (req.method == "GET" && IsUiPath(req.path)) {
      route_ = "/ui";
      return Reply(UiResponse(req.path, request_id_));
    }
    if (lane == api::Lane::kProbe) return Reply(srv_.api.Handle(req));  // never queued
    if (lane == api::Lane::kHeavy) return RunHeavy(std::move(req));
    net::post(*srv_.workers, [self = shared_from_this(), req = std::move(req)]() mutable {
      api::HttpResponse res = self->srv_.api.Handle(req);
      net::post(self->stream_.get_executor(), [self, res = std::move(res)]() mutable { self->Reply(std::move(res)); });
    });
  }

  // A batch match or distance matrix: admitted to the heavy pool by its
  // estimate, or refused (429 with Retry-After, 413 when it can never fit);
  // once admitted, stopped by its deadline, its client leaving or shutdown.
  void RunHeavy(api::HttpRequest req) {
    const api::WorkEstimate est = srv_.api.Estimate(req);
    auto stop = std::make_shared<StopToken>(After(srv_.opts.work_deadline_s), srv_.opts.work_deadline_s);
    srv_.stops.Track(stop);
    auto job = [self = shared_from_this(), stop, req = std::move(req)]() mutable {
      req.stop = stop.get();
      api::HttpResponse res = stop->stopped() ? api::ErrorResponse(stop->status(), self->request_id_)
                                              : self->srv_.api.Handle(req);
      self->srv_.stops.Untrack(stop);
      net::post(self->stream_.get_executor(), [self, res = std::move(res)]() mutable {
        self->heavy_running_ = false;
        beast::error_code ignored;
        self->stream_.socket().cancel(ignored);  // the watch for the client leaving
        self->Reply(std::move(res));
      });
    };
    const WorkPool::Admission a = srv_.heavy->Submit(est.peak_bytes, std::move(job));
    if (a == WorkPool::Admission::kAdmitted) {
      heavy_running_ = true;
      return WatchPeer(stop);
    }
    srv_.stops.Untrack(stop);
    Reply(HeavyRefusal(a, est, srv_.opts, srv_.heavy->admitted_bytes(), srv_.heavy->ExpectedWaitS(), request_id_));
  }

  // While heavy work runs for this connection: a close or reset from the
  // client stops it. (Bytes from the client, a pipelined request, end the
  // watch: the client is there.) HTTP/1.1 clients do not half-close while
  // they wait for an answer; one that does is taken as gone.
  void WatchPeer(std::shared_ptr<StopToken> stop) {
    stream_.socket().async_wait(tcp::socket::wait_read, [self = shared_from_this(), stop](beast::error_code ec) {
      if (ec || !self->heavy_running_) return;
      char c;
      const ssize_t n = ::recv(self->stream_.socket().native_handle(), &c, 1, MSG_PEEK | MSG_DONTWAIT);
      if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK)) {
        stop->Cancel(StopToken::Reason::kClientGone);
        self->keep_alive_ = false;
      } else if (n < 0) {
        self->WatchPeer(stop);  // a spurious wake-up
      }
    });
  }

  // What the API would refuse from this header alone; the server's own
  // routes (/metrics, the console) are answered after the body as before.
  std::optional<api::HttpResponse> Admit() {
    if (req_.method == "GET" && (req_.path == "/metrics" || IsUiPath(req_.path))) return std::nullopt;
    auto refused = srv_.api.Admit(req_);
    if (refused) {
      route_ = api::RestApi::RouteOf(req_.method, req_.path);
      ++srv_.in_flight;
    }
    return refused;
  }

  // Framing errors and limits answered before the API sees the request.
  api::HttpResponse Error(int status, const Status& s) {
    ++srv_.in_flight;
    return api::ErrorResponse(s, request_id_, status);
  }

  void Reply(api::HttpResponse res) {
    const bool keep = keep_alive_ && !srv_.closing;
    const int status = res.status;
    if (head_) {  // the GET's headers, Content-Length included, and no body (RFC 9110, 9.3.2)
      auto msg = std::make_shared<http::response<http::empty_body>>(static_cast<http::status>(status), 11);
      SetHeaders(res, keep, msg.get());
      msg->content_length(res.body.size());
      return Write(msg, keep, status, 0);
    }
    auto msg = std::make_shared<http::response<http::string_body>>(static_cast<http::status>(status), 11);
    SetHeaders(res, keep, msg.get());
    msg->body() = std::move(res.body);
    msg->prepare_payload();
    const size_t out = msg->body().size();
    Write(msg, keep, status, out);
  }

  template <typename Message>
  void SetHeaders(const api::HttpResponse& res, bool keep, Message* msg) const {
    msg->set(http::field::server, "deltamapd");
    msg->set(http::field::content_type, res.content_type);
    msg->set("X-Request-Id", request_id_);
    for (const auto& [k, v] : res.headers) msg->set(k, v);
    msg->keep_alive(keep);
  }

  template <typename Message>
  void Write(std::shared_ptr<Message> msg, bool keep, int status, size_t out) {
    stream_.expires_after(
        std::chrono::duration_cast<std::chrono::steady_clock::duration>(Clock(srv_.opts.write_timeout_s)));
    http::async_write(stream_, *msg,
                      [self = shared_from_this(), msg, keep, status, out](beast::error_code ec, std::size_t) {
                        self->Finish(status, out);
                        if (ec || !keep) return self->Close();
                        self->ReadHeader();
                      });
  }

  void Finish(int status, size_t out) {
    const double dur = NowS() - start_;
    if (srv_.metrics) srv_.metrics->ObserveRequest(method_, route_.empty() ? "unmatched" : route_, status, dur);
    nlohmann::json line = {
        {"ts", std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count()},
        {"level", status >= 500 ? "error" : "info"},
        {"msg", "request"},
        {"request_id", request_id_},
        {"method", method_},
        {"route", route_.empty() ? "unmatched" : route_},
        {"status", status},
        {"dur_ms", dur * 1000.0},
        {"bytes_in", bytes_in_},
        {"bytes_out", out}};
    srv_.Log(line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    route_.clear();
    bytes_in_ = 0;
    --srv_.in_flight;
  }

  void Close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buf_;  // at most max_header_bytes + kBodyReadBytes
  ServerCore& srv_;
  std::string address_;      // the client's address (the pre-authentication ledger's key)
  size_t preauth_held_ = 0;  // what this connection's unfinished header holds in the ledger
  TimePoint request_deadline_{};
  net::steady_timer deadline_{stream_.get_executor()};
  bool deadline_hit_ = false;
  bool reading_body_ = false;  // between the header and the end of the body
  bool heavy_running_ = false;  // heavy work for this connection is admitted and unanswered
  size_t extension_bytes_ = 0;  // chunk extensions of this request so far
  std::function<void(std::uint64_t, beast::string_view, beast::error_code&)> on_chunk_ =
      [this](std::uint64_t, beast::string_view ext, beast::error_code& ec) {
        extension_bytes_ += ext.size();
        if (extension_bytes_ > srv_.opts.max_chunk_extension_bytes) ec = http::error::bad_chunk_extension;
      };
  std::optional<http::request_parser<http::empty_body>> header_;
  std::optional<http::request_parser<http::string_body>> body_;
  std::string method_, target_, request_id_, route_;
  bool head_ = false;  // a HEAD request: routed as GET, answered without the body
  api::HttpRequest req_;  // built from the header in OnHeader; OnBody adds the body
  bool keep_alive_ = true;
  double start_ = 0;
  size_t bytes_in_ = 0;
};

}  // namespace

void ServerCore::Accept() {
  acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
    if (closing) return;
    if (ec == net::error::no_descriptors || ec == net::error::no_buffer_space || ec == net::error::no_memory) {
      // Out of file descriptors: the pending connection stays queued, so an
      // immediate retry would fail again at once and burn a core. Back off.
      Log(nlohmann::json{{"level", "warn"}, {"msg", "accept failed, backing off"}, {"detail", ec.message()}}.dump(
          -1, ' ', false, nlohmann::json::error_handler_t::replace));
      if (!accept_backoff) accept_backoff.emplace(acceptor.get_executor());
      accept_backoff->expires_after(std::chrono::milliseconds(100));
      accept_backoff->async_wait([this](beast::error_code) {
        if (!closing) Accept();
      });
      return;
    }
    if (!ec) {
      auto conn = std::make_shared<Conn>(std::move(socket), *this);
      if (opts.max_connections && connections > opts.max_connections)
        conn->Reject();
      else
        conn->Run();
    }
    Accept();
  });
}

struct HttpServer::Impl : ServerCore {
  using ServerCore::ServerCore;
};

HttpServer::HttpServer(api::RestApi& api, Metrics* metrics, ServerOptions opts)
    : impl_(std::make_unique<Impl>(api, metrics, std::move(opts))) {}

HttpServer::~HttpServer() { Shutdown(0); }

Status HttpServer::Start() {
  Impl& I = *impl_;
  beast::error_code ec;
  const auto addr = net::ip::make_address(I.opts.host, ec);
  if (ec) return Status::InvalidArgument("bad listen address '" + I.opts.host + "': " + ec.message());
  const tcp::endpoint ep(addr, I.opts.port);
  I.acceptor.open(ep.protocol(), ec);
  if (!ec) I.acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) I.acceptor.bind(ep, ec);
  if (!ec) I.acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec)
    return Status::Unavailable("cannot listen on " + I.opts.host + ":" + std::to_string(I.opts.port) + ": " +
                               ec.message());
  I.port = I.acceptor.local_endpoint().port();
  I.workers = std::make_unique<net::thread_pool>(static_cast<size_t>(std::max(1, I.opts.workers)));
  I.heavy = std::make_unique<WorkPool>(
      WorkPool::Options{std::max(1, I.opts.heavy_workers), I.opts.heavy_queue, I.opts.heavy_memory_bytes});
  I.guard.emplace(net::make_work_guard(I.ioc));
  I.Accept();
  for (int i = 0; i < std::max(1, I.opts.io_threads); ++i) I.threads.emplace_back([&I] { I.ioc.run(); });
  I.started = true;
  return Status::Ok();
}

uint16_t HttpServer::port() const { return impl_->port; }
size_t HttpServer::in_flight() const { return impl_->in_flight; }

void HttpServer::Shutdown(double grace_s) {
  Impl& I = *impl_;
  if (!I.started) return;
  I.started = false;
  I.closing = true;
  I.api.SetShuttingDown();
  // Close the acceptor on its strand and wait for it, so no connection is
  // accepted once Shutdown has begun (ioc.stop() below could otherwise drop
  // the posted close).
  std::promise<void> closed;
  net::post(I.acceptor.get_executor(), [&I, &closed] {
    beast::error_code ec;
    I.acceptor.close(ec);
    closed.set_value();
  });
  closed.get_future().wait_for(std::chrono::seconds(5));
  const double deadline = NowS() + grace_s;
  while (I.in_flight > 0 && NowS() < deadline) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  // The grace is over: heavy work still queued or running stops at its next
  // checkpoint and is answered 503 (the I/O threads still run).
  I.stops.StopAll(StopToken::Reason::kShutdown);
  I.heavy->Join();
  I.workers->join();
  // What they answered is still being written (and logged) on the I/O
  // threads: a moment for it before they stop.
  const double written = NowS() + 2.0;
  while (I.in_flight > 0 && NowS() < written) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  I.guard.reset();
  I.ioc.stop();
  for (auto& t : I.threads) t.join();
  I.threads.clear();
}

}  // namespace deltamap::server
