#ifndef TOPOMAP_SERVER_WEB_HTTP_FRONT_H_
#define TOPOMAP_SERVER_WEB_HTTP_FRONT_H_

#include <chrono>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/service_context.h"

namespace topomap::server::web {

struct HttpFrontOptions {
  // HOST:PORT (topomapd --http-listen); port 0 = any free port (port()).
  std::string listen = "127.0.0.1:0";
  // Worker threads of the HTTP server. Each open event stream holds one,
  // and so does each keep-alive connection while it is open.
  int threads = 16;
  // Event streams (/api/maps/M/events) open at once, all clients together;
  // beyond: 429. Below `threads`, so that the page's other requests always
  // find a thread. Each one also takes a slot of the server's StreamLimiter
  // (the per-peer and total caps WatchMap counts against).
  int max_event_streams = 8;
  // An event stream with nothing to send writes an SSE comment this often,
  // so a vanished browser's stream ends.
  std::chrono::milliseconds keepalive{15000};

  // OK, or InvalidArgument naming the bad field.
  absl::Status Validate() const;
};

// The operator page's HTTP server (topomapd --http-listen; cpp-httplib):
// the page itself (server/web/index.html, app.js and style.css, embedded
// in the binary at build time) and a small JSON API over the same engine
// and watch hub as the gRPC services (never over gRPC, never SQL):
//
//   GET /api/maps                      ListMaps, with each map's counts
//   GET /api/maps/M/graph[?cells=1]    places, edges, loop constraints,
//                                      vehicles with their tracks [, cells]
//   GET /api/maps/M/path?from=P&to=Q[&algorithm=dijkstra|astar]
//                                      the planner's path between places
//   GET /api/maps/M/events             Server-Sent Events of WatchMap's
//                                      changes ("ready", then "change",
//                                      "gap", "deleted")
//
// JSON shapes: web_json.h. Errors are {"error", "code"} with the HTTP status
// of web::HttpStatus. With tokens on (ctx.authorizer enabled), every request,
// the page's files included, needs a read token: "Authorization: Bearer T"
// or "?token=T" (EventSource cannot set headers); 401 otherwise.
//
// Threading: Start and Stop from one thread; handlers run on the HTTP
// server's own threads and only call thread-safe parts of `ctx`.
class HttpFront {
 public:
  // Binds and starts serving. `ctx` (engine, hub, authorizer, logger; the
  // stream limiter may be null) must outlive the front. Errors:
  // InvalidArgument (options), Unavailable (cannot bind).
  static absl::StatusOr<std::unique_ptr<HttpFront>> Start(
      const HttpFrontOptions& options, const ServiceContext& ctx);
  ~HttpFront();  // Stop()

  int port() const { return port_; }
  // Idempotent. Refuses new connections, ends the event streams and waits
  // for the handlers in flight.
  void Stop();

  struct Impl;

 private:
  HttpFront() = default;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
};

}  // namespace topomap::server::web

#endif  // TOPOMAP_SERVER_WEB_HTTP_FRONT_H_
