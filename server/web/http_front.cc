#include "server/web/http_front.h"

#include <sys/socket.h>

#include <atomic>
#include <optional>
#include <string_view>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/string_view.h"
#include "core/common/status_macros.h"
#include "server/log_safe.h"
#include "server/proto_conversion.h"
#include "server/web/web_assets.h"
#include "server/web/web_json.h"

// Last: its macros clash with Eigen's templates (seen with 0.11.4).
#include <httplib.h>  // NOLINT(build/include_order)

namespace topomap::server::web {
namespace {

using nlohmann::json;

const char* ContentType(absl::string_view name) {
  if (absl::EndsWith(name, ".html")) return "text/html; charset=utf-8";
  if (absl::EndsWith(name, ".js")) return "text/javascript; charset=utf-8";
  if (absl::EndsWith(name, ".css")) return "text/css; charset=utf-8";
  return "application/octet-stream";
}

const EmbeddedAsset* FindAsset(absl::string_view name) {
  for (const EmbeddedAsset& a : kEmbeddedAssets) {
    if (name == a.name) return &a;
  }
  return nullptr;
}

// The gRPC peer form ("ipv4:10.0.0.7", "ipv6:[::1]"), so that an event
// stream and a WatchMap from one host count against the same per-peer cap
// (StreamLimiter::PeerHost drops the port).
std::string PeerOf(const httplib::Request& req) {
  if (req.remote_addr.find(':') != std::string::npos) {
    return absl::StrCat("ipv6:[", req.remote_addr, "]:", req.remote_port);
  }
  return absl::StrCat("ipv4:", req.remote_addr, ":", req.remote_port);
}

// "Bearer T" from the Authorization header, or from ?token=T.
std::optional<std::string> Authorization(const httplib::Request& req) {
  if (req.has_header("Authorization")) {
    return req.get_header_value("Authorization");
  }
  if (req.has_param("token")) {
    return absl::StrCat("Bearer ", req.get_param_value("token"));
  }
  return std::nullopt;
}

void SendJson(httplib::Response& res, int status, const json& body) {
  res.status = status;
  res.set_header("Cache-Control", "no-store");
  res.set_content(body.dump(), "application/json");
}

void SendError(httplib::Response& res, const absl::Status& status) {
  SendJson(res, HttpStatus(status.code()), ErrorJson(status));
}

// Percent-encodes all but RFC 3986's unreserved characters.
std::string UrlEncode(absl::string_view s) {
  std::string out;
  for (unsigned char c : s) {
    if (absl::ascii_isalnum(c) || c == '-' || c == '_' || c == '.' ||
        c == '~') {
      out += static_cast<char>(c);
    } else {
      absl::StrAppend(&out, "%", absl::Hex(c, absl::kZeroPad2));
    }
  }
  return out;
}

// An SSE event: "event: NAME\ndata: JSON\n\n" (JSON dumps on one line).
std::string Event(absl::string_view name, const json& data) {
  return absl::StrCat("event: ", name, "\ndata: ", data.dump(), "\n\n");
}

}  // namespace

struct HttpFront::Impl {
  Impl(const HttpFrontOptions& o, const ServiceContext& c)
      : options(o), ctx(c) {}

  // One open event stream: the watcher, its StreamLimiter slot and its
  // place among max_event_streams, released when the response is done.
  struct EventStream {
    Impl* front;
    MapId map;
    std::shared_ptr<WatchHub::Watcher> watcher;
    std::unique_ptr<StreamLimiter::Slot> slot;
    bool ready_sent = false;
    std::chrono::steady_clock::time_point last_write;
    ~EventStream() {
      if (watcher != nullptr) front->ctx.hub->Unsubscribe(map, watcher);
      front->open_streams.fetch_sub(1);
    }
  };

  void Routes();
  void Maps(httplib::Response& res);
  void Graph(const httplib::Request& req, httplib::Response& res);
  void Path(const httplib::Request& req, httplib::Response& res);
  void Events(const httplib::Request& req, httplib::Response& res);
  bool NextEvent(EventStream& s, httplib::DataSink& sink);

  const HttpFrontOptions options;
  const ServiceContext& ctx;
  httplib::Server http;
  std::thread listener;
  std::atomic<bool> stopping{false};
  std::atomic<int> open_streams{0};
};

absl::Status HttpFrontOptions::Validate() const {
  const size_t c = listen.rfind(':');
  int p = -1;
  if (c == std::string::npos || c == 0 ||
      !absl::SimpleAtoi(listen.substr(c + 1), &p) || p < 0 || p > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("http-listen: '", listen, "' is not HOST:PORT"));
  }
  if (threads < 2 || threads > 256) {
    return absl::InvalidArgumentError("http threads: must be in [2, 256]");
  }
  if (max_event_streams < 1 || max_event_streams >= threads) {
    return absl::InvalidArgumentError(
        "http max_event_streams: must be in [1, threads)");
  }
  if (keepalive.count() <= 0) {
    return absl::InvalidArgumentError("http keepalive: must be positive");
  }
  return absl::OkStatus();
}

void HttpFront::Impl::Routes() {
  // SO_REUSEADDR only: cpp-httplib's default adds SO_REUSEPORT, with which
  // a second server would bind a port in use and share it silently.
  http.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  http.new_task_queue = [n = options.threads] {
    return new httplib::ThreadPool(n);
  };
  // A keep-alive connection holds a worker thread while it is open.
  http.set_keep_alive_max_count(50);
  http.set_keep_alive_timeout(2);
  http.set_pre_routing_handler([this](const httplib::Request& req,
                                      httplib::Response& res) {
    // Nothing the page loads may come from elsewhere.
    res.set_header("Content-Security-Policy",
                   "default-src 'self'; img-src 'self' data:");
    res.set_header("X-Content-Type-Options", "nosniff");
    const std::optional<std::string> auth = Authorization(req);
    std::optional<std::string_view> view;
    if (auth.has_value()) view = *auth;
    if (absl::Status s = ctx.authorizer->Check(view, Access::kRead); !s.ok()) {
      if (s.code() == absl::StatusCode::kUnauthenticated) {
        res.set_header("WWW-Authenticate", "Bearer realm=\"topomap\"");
      }
      SendError(res, s);
      ctx.logger->warn("HTTP {} {} from {}: {}", req.method, LogSafe(req.path),
                       req.remote_addr, s.ToString());
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });
  http.set_logger(
      [this](const httplib::Request& req, const httplib::Response& res) {
        ctx.logger->debug("HTTP {} {} from {}: {}", req.method,
                          LogSafe(req.path), req.remote_addr, res.status);
      });
  auto asset = [](const char* name) {
    const EmbeddedAsset* a = FindAsset(name);
    return [a](const httplib::Request& req, httplib::Response& res) {
      std::string body(reinterpret_cast<const char*>(a->data), a->size);
      // The page was opened as /?token=T (checked already): its script and
      // style sheet need the token too, and a browser asks for them without.
      if (req.has_param("token") && absl::EndsWith(a->name, ".html")) {
        const std::string q =
            "?token=" + UrlEncode(req.get_param_value("token"));
        absl::StrReplaceAll(
            {{"src=\"app.js\"", "src=\"app.js" + q + "\""},
             {"href=\"style.css\"", "href=\"style.css" + q + "\""}},
            &body);
      }
      res.set_content(body, ContentType(a->name));
    };
  };
  http.Get("/", asset("index.html"));
  http.Get("/index.html", asset("index.html"));
  http.Get("/app.js", asset("app.js"));
  http.Get("/style.css", asset("style.css"));
  http.Get("/api/maps", [this](const httplib::Request&,
                               httplib::Response& res) { Maps(res); });
  http.Get(R"(/api/maps/([^/]+)/graph)",
           [this](const httplib::Request& req, httplib::Response& res) {
             Graph(req, res);
           });
  http.Get(R"(/api/maps/([^/]+)/path)",
           [this](const httplib::Request& req, httplib::Response& res) {
             Path(req, res);
           });
  http.Get(R"(/api/maps/([^/]+)/events)",
           [this](const httplib::Request& req, httplib::Response& res) {
             Events(req, res);
           });
}

void HttpFront::Impl::Maps(httplib::Response& res) {
  std::vector<engine::MapInfo> maps;
  for (const MapId& id : ctx.engine->ListMaps()) {
    // A map deleted since ListMaps is left out.
    if (auto info = ctx.engine->Describe(id); info.ok()) {
      maps.push_back(*std::move(info));
    }
  }
  SendJson(res, 200, MapListJson(maps, ctx.engine->UnavailableMaps()));
}

void HttpFront::Impl::Graph(const httplib::Request& req,
                            httplib::Response& res) {
  const std::string id = req.matches[1];
  if (absl::Status s = CheckId("map", id); !s.ok()) return SendError(res, s);
  GraphJsonOptions o;
  o.cells = req.get_param_value("cells") == "1";
  json out;
  absl::Status s = ctx.engine->Read(
      MapId(id),
      [&](const engine::MapState& state) { out = GraphJson(state, o); });
  if (!s.ok()) return SendError(res, s);
  SendJson(res, 200, out);
}

void HttpFront::Impl::Path(const httplib::Request& req,
                           httplib::Response& res) {
  const std::string id = req.matches[1];
  if (absl::Status s = CheckId("map", id); !s.ok()) return SendError(res, s);
  int64_t from = 0, to = 0;
  if (!absl::SimpleAtoi(req.get_param_value("from"), &from) ||
      !absl::SimpleAtoi(req.get_param_value("to"), &to)) {
    return SendError(res, absl::InvalidArgumentError(
                              "from, to: place ids (integers) are required"));
  }
  engine::PlanRequest plan;
  plan.map = MapId(id);
  plan.from = engine::PathEndpoint::AtPlace(PlaceId(from));
  plan.to = engine::PathEndpoint::AtPlace(PlaceId(to));
  const std::string algorithm = req.get_param_value("algorithm");
  if (algorithm == "dijkstra") {
    plan.options.algorithm = planning::Algorithm::kDijkstra;
  } else if (!algorithm.empty() && algorithm != "astar") {
    return SendError(res, absl::InvalidArgumentError(
                              "algorithm: must be astar or dijkstra"));
  }
  absl::StatusOr<planning::PathResult> path = ctx.engine->Plan(plan);
  if (!path.ok()) return SendError(res, path.status());
  absl::StatusOr<engine::ApiFrame> frame = FrameOf(ctx, plan.map);
  if (!frame.ok()) return SendError(res, frame.status());
  SendJson(res, 200, PathJson(*path, *frame));
}

void HttpFront::Impl::Events(const httplib::Request& req,
                             httplib::Response& res) {
  const std::string id = req.matches[1];
  if (absl::Status s = CheckId("map", id); !s.ok()) return SendError(res, s);
  if (open_streams.fetch_add(1) >= options.max_event_streams) {
    open_streams.fetch_sub(1);
    return SendError(res, absl::ResourceExhaustedError(absl::StrCat(
                              "too many event streams open (at most ",
                              options.max_event_streams, ")")));
  }
  auto s = std::make_shared<EventStream>();
  s->front = this;  // from here on, its destructor gives the count back
  s->map = MapId(id);
  if (ctx.stream_limiter != nullptr) {
    std::string token;
    if (ctx.authorizer->enabled()) token = Authorization(req).value_or("");
    auto slot = ctx.stream_limiter->Acquire(PeerOf(req), token);
    if (!slot.ok()) return SendError(res, slot.status());
    s->slot = *std::move(slot);
  }
  // Subscribed before the map is looked up, as WatchMap does, so that no
  // change committed after the check is missed; resync_on_gap: a page that
  // falls behind re-reads the graph rather than losing its stream.
  s->watcher = ctx.hub->Subscribe(s->map, /*resync_on_gap=*/true);
  if (absl::Status st = ctx.engine->Describe(s->map).status(); !st.ok()) {
    return SendError(res, st);
  }
  ctx.logger->info("HTTP event stream of map {} opened by {}", LogSafe(id),
                   req.remote_addr);
  res.set_header("Cache-Control", "no-store");
  res.set_chunked_content_provider(
      "text/event-stream",
      [this, s](size_t, httplib::DataSink& sink) {
        return NextEvent(*s, sink);
      },
      [this, s](bool) {
        ctx.logger->info("HTTP event stream of map {} closed",
                         LogSafe(s->map.value()));
      });
}

// Called by httplib until it returns false or calls sink.done(); each call
// waits at most 200 ms, so Stop() is seen that soon.
bool HttpFront::Impl::NextEvent(EventStream& s, httplib::DataSink& sink) {
  const auto now = std::chrono::steady_clock::now();
  auto write = [&](const std::string& text) {
    s.last_write = now;
    return sink.write(text.data(), text.size());
  };
  if (!s.ready_sent) {
    // The page reads the graph once this arrives: the watcher exists, so
    // nothing after that read can be missed.
    s.ready_sent = true;
    return write(absl::StrCat("retry: 2000\n",
                              Event("ready", json{{"map", s.map.value()}})));
  }
  if (stopping.load()) {
    sink.done();
    return true;
  }
  v1::MapChange change;
  switch (s.watcher->Wait(std::chrono::milliseconds(200), &change)) {
    case WatchHub::Watcher::Next::kChange: {
      const char* name = change.gap()           ? "gap"
                         : change.map_deleted() ? "deleted"
                                                : "change";
      return write(Event(name, ChangeJson(change)));
    }
    case WatchHub::Watcher::Next::kTimeout:
      if (now - s.last_write >= options.keepalive) return write(": idle\n\n");
      return sink.is_writable();
    case WatchHub::Watcher::Next::kClosed:
    case WatchHub::Watcher::Next::kOverflow:
      sink.done();
      return true;
  }
  return false;
}

absl::StatusOr<std::unique_ptr<HttpFront>> HttpFront::Start(
    const HttpFrontOptions& options, const ServiceContext& ctx) {
  TOPOMAP_RETURN_IF_ERROR(options.Validate());
  std::unique_ptr<HttpFront> front(new HttpFront());
  front->impl_ = std::make_unique<Impl>(options, ctx);
  Impl& impl = *front->impl_;
  impl.Routes();
  const size_t c = options.listen.rfind(':');
  std::string host = options.listen.substr(0, c);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  int port = std::stoi(options.listen.substr(c + 1));
  if (port == 0) {
    port = impl.http.bind_to_any_port(host);
  } else if (!impl.http.bind_to_port(host, port)) {
    port = -1;
  }
  if (port <= 0) {
    return absl::UnavailableError(absl::StrCat(
        "cannot listen on ", options.listen,
        " (--http-listen): the address is in use or not an address of this "
        "machine"));
  }
  front->port_ = port;
  impl.listener = std::thread([&impl] { impl.http.listen_after_bind(); });
  // stop() is a no-op until listening has begun: wait for it, so that a
  // Stop() right after Start() cannot miss it.
  while (!impl.http.is_running()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return front;
}

HttpFront::~HttpFront() { Stop(); }

void HttpFront::Stop() {
  if (impl_ == nullptr || !impl_->listener.joinable()) return;
  impl_->stopping.store(true);
  impl_->http.stop();
  // Returns once every worker thread has finished its connection.
  impl_->listener.join();
}

}  // namespace topomap::server::web
