#include "server/server_metrics.h"

#include <httplib.h>
#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/histogram.h>
#include <prometheus/metric_family.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>
#include <sys/socket.h>

#include <exception>
#include <filesystem>
#include <map>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "core/engine/map_engine.h"

namespace topomap::server {
namespace {

using prometheus::Histogram;

// 0.5 ms .. ~16 s: a health check to a big GetMapGraph.
Histogram::BucketBoundaries RpcBuckets() {
  Histogram::BucketBoundaries b;
  for (double v = 0.0005; v < 20.0; v *= 2) b.push_back(v);
  return b;
}

// 0.25 ms .. ~8 s: a database commit to a SIFT on a 4k frame.
Histogram::BucketBoundaries StageBuckets() {
  Histogram::BucketBoundaries b;
  for (double v = 0.00025; v < 10.0; v *= 2) b.push_back(v);
  return b;
}

// "/pkg.Service/Method" -> {"pkg.Service", "Method"}.
std::pair<std::string, std::string> SplitMethod(std::string_view full) {
  if (!full.empty() && full.front() == '/') full.remove_prefix(1);
  const size_t slash = full.rfind('/');
  if (slash == std::string_view::npos) return {"", std::string(full)};
  return {std::string(full.substr(0, slash)),
          std::string(full.substr(slash + 1))};
}

const char* CodeName(grpc::StatusCode code) {
  static const char* kNames[] = {"OK",
                                 "CANCELLED",
                                 "UNKNOWN",
                                 "INVALID_ARGUMENT",
                                 "DEADLINE_EXCEEDED",
                                 "NOT_FOUND",
                                 "ALREADY_EXISTS",
                                 "PERMISSION_DENIED",
                                 "RESOURCE_EXHAUSTED",
                                 "FAILED_PRECONDITION",
                                 "ABORTED",
                                 "OUT_OF_RANGE",
                                 "UNIMPLEMENTED",
                                 "INTERNAL",
                                 "UNAVAILABLE",
                                 "DATA_LOSS",
                                 "UNAUTHENTICATED"};
  const int i = static_cast<int>(code);
  return i >= 0 && i < 17 ? kNames[i] : "UNKNOWN";
}

prometheus::ClientMetric Gauge(std::vector<prometheus::ClientMetric::Label> l,
                               double value) {
  prometheus::ClientMetric m;
  m.label = std::move(l);
  m.gauge.value = value;
  return m;
}

prometheus::MetricFamily GaugeFamily(std::string name, std::string help) {
  prometheus::MetricFamily f;
  f.name = std::move(name);
  f.help = std::move(help);
  f.type = prometheus::MetricType::Gauge;
  return f;
}

}  // namespace

struct ServerMetrics::Families {
  explicit Families(prometheus::Registry& r)
      : rpcs(prometheus::BuildCounter()
                 .Name("topomap_rpcs_total")
                 .Help("Finished rpcs by service, method and status code")
                 .Register(r)),
        rpc_seconds(prometheus::BuildHistogram()
                        .Name("topomap_rpc_duration_seconds")
                        .Help("Rpc latency, from dispatch to the status sent")
                        .Register(r)),
        frames(prometheus::BuildCounter()
                   .Name("topomap_frames_ingested_total")
                   .Help("Frames committed per map (duplicates not counted)")
                   .Register(r)),
        localized(prometheus::BuildCounter()
                      .Name("topomap_frames_localized_total")
                      .Help("Committed frames localised against the map")
                      .Register(r)),
        stage_seconds(prometheus::BuildHistogram()
                          .Name("topomap_frame_stage_seconds")
                          .Help("Time of a frame's perception, apply and "
                                "store stages, per map")
                          .Register(r)),
        checkpoint_seconds(prometheus::BuildHistogram()
                               .Name("topomap_checkpoint_seconds")
                               .Help("Time to write one map checkpoint")
                               .Register(r)),
        checkpoint_hist(checkpoint_seconds.Add({}, StageBuckets())) {}

  prometheus::Family<prometheus::Counter>& rpcs;
  prometheus::Family<Histogram>& rpc_seconds;
  prometheus::Family<prometheus::Counter>& frames;
  prometheus::Family<prometheus::Counter>& localized;
  prometheus::Family<Histogram>& stage_seconds;
  prometheus::Family<Histogram>& checkpoint_seconds;
  Histogram& checkpoint_hist;
};

// The state gauges, computed at each scrape from the sources.
class ServerMetrics::StateCollector final : public prometheus::Collectable {
 public:
  explicit StateCollector(MetricsSources s) : s_(std::move(s)) {}

  std::vector<prometheus::MetricFamily> Collect() const override {
    std::vector<prometheus::MetricFamily> out;
    const engine::MapEngine* engine = s_.engine ? s_.engine() : nullptr;
    if (engine != nullptr) CollectMaps(*engine, &out);
    if (s_.open_streams) {
      auto f = GaugeFamily("topomap_open_streams",
                           "Long-lived calls open: ingest streams, map and "
                           "health watchers");
      f.metric.push_back(Gauge({}, s_.open_streams()));
      out.push_back(std::move(f));
    }
    if (s_.watchers) {
      auto f = GaugeFamily("topomap_map_watchers", "Open WatchMap streams");
      f.metric.push_back(Gauge({}, s_.watchers()));
      out.push_back(std::move(f));
    }
    if (!s_.db_path.empty()) {
      double bytes = 0;
      for (const char* suffix : {"", "-wal"}) {
        std::error_code ec;
        const auto n =
            std::filesystem::file_size(absl::StrCat(s_.db_path, suffix), ec);
        if (!ec) bytes += static_cast<double>(n);
      }
      auto f = GaugeFamily("topomap_database_bytes",
                           "Size of the SQLite database and its WAL");
      f.metric.push_back(Gauge({}, bytes));
      out.push_back(std::move(f));
    }
    return out;
  }

 private:
  void CollectMaps(const engine::MapEngine& engine,
                   std::vector<prometheus::MetricFamily>* out) const {
    auto maps = GaugeFamily("topomap_maps", "Maps served");
    auto cells = GaugeFamily("topomap_cells", "GCS cells per map and sensor");
    auto places = GaugeFamily("topomap_places", "Places per map");
    auto edges = GaugeFamily("topomap_place_edges", "Place edges per map");
    auto vehicles =
        GaugeFamily("topomap_vehicles", "Vehicles per map by tracking state");
    const std::vector<MapId> ids = engine.ListMaps();
    maps.metric.push_back(Gauge({}, static_cast<double>(ids.size())));
    for (const MapId& id : ids) {
      absl::StatusOr<engine::MapInfo> info = engine.Describe(id);
      if (!info.ok()) continue;  // deleted meanwhile
      const std::string& m = id.value();
      for (const engine::SensorInfo& sensor : info->sensors) {
        cells.metric.push_back(Gauge(
            {{"map", m}, {"sensor", sensor.config.id.value()}}, sensor.nodes));
      }
      places.metric.push_back(Gauge({{"map", m}}, info->places));
      edges.metric.push_back(Gauge({{"map", m}}, info->place_edges));
      std::map<std::string, int> by_state;
      for (engine::TrackingState st :
           {engine::TrackingState::kTracking, engine::TrackingState::kCoasting,
            engine::TrackingState::kLost,
            engine::TrackingState::kRelocalized}) {
        by_state[engine::TrackingStateName(st)] = 0;
      }
      for (const engine::VehicleInfo& v : info->vehicles) {
        ++by_state[engine::TrackingStateName(v.tracking)];
      }
      for (const auto& [state, n] : by_state) {
        vehicles.metric.push_back(Gauge({{"map", m}, {"state", state}}, n));
      }
    }
    for (auto* f : {&maps, &cells, &places, &edges, &vehicles}) {
      out->push_back(std::move(*f));
    }
  }

  const MetricsSources s_;
};

ServerMetrics::ServerMetrics(MetricsSources sources)
    : registry_(std::make_shared<prometheus::Registry>()),
      families_(std::make_unique<Families>(*registry_)),
      state_(std::make_shared<StateCollector>(std::move(sources))) {}

struct ServerMetrics::Endpoint {
  httplib::Server http;
  std::thread listener;
};

ServerMetrics::~ServerMetrics() {
  // No scrape runs past this point: stop() returns once the listener has
  // finished its connections.
  if (endpoint_ != nullptr && endpoint_->listener.joinable()) {
    endpoint_->http.stop();
    endpoint_->listener.join();
  }
}

absl::Status ServerMetrics::Listen(const std::string& listen) {
  const auto refused = [&listen](const char* why) {
    return absl::UnavailableError(absl::StrCat(
        "--metrics-listen ", listen, ": cannot listen (", why,
        "); is the port in use, or not an address of this machine?"));
  };
  const size_t colon = listen.rfind(':');
  int port = 0;
  if (colon == std::string::npos ||
      !absl::SimpleAtoi(listen.substr(colon + 1), &port) || port < 0 ||
      port > 65535) {
    return refused("not HOST:PORT");
  }
  std::string host = listen.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  auto endpoint = std::make_unique<Endpoint>();
  // SO_REUSEADDR only: cpp-httplib's default adds SO_REUSEPORT, with which
  // a second server would bind a port in use and share it silently.
  endpoint->http.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  // Two workers are plenty for a scraper or two.
  endpoint->http.new_task_queue = [] { return new httplib::ThreadPool(2); };
  endpoint->http.Get(
      "/metrics", [this](const httplib::Request&, httplib::Response& res) {
        res.set_content(Text(), "text/plain; version=0.0.4; charset=utf-8");
      });
  if (port == 0) {
    port = endpoint->http.bind_to_any_port(host);
  } else if (!endpoint->http.bind_to_port(host, port)) {
    port = -1;
  }
  if (port <= 0) return refused("the address cannot be bound");
  Endpoint& e = *endpoint;
  e.listener = std::thread([&e] { e.http.listen_after_bind(); });
  // stop() is a no-op until listening has begun: wait for it.
  while (!e.http.is_running()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  endpoint_ = std::move(endpoint);
  port_ = port;
  return absl::OkStatus();
}

void ServerMetrics::ObserveRpc(std::string_view full_method,
                               grpc::StatusCode code, double seconds) {
  auto [service, method] = SplitMethod(full_method);
  const prometheus::Labels labels = {
      {"service", service}, {"method", method}, {"code", CodeName(code)}};
  families_->rpcs.Add(labels).Increment();
  families_->rpc_seconds.Add(labels, RpcBuckets()).Observe(seconds);
}

void ServerMetrics::ObserveFrame(const MapId& map,
                                 const engine::IngestResult& result) {
  if (result.duplicate) return;
  families_->frames.Add({{"map", map.value()}}).Increment();
  if (result.localized) {
    families_->localized.Add({{"map", map.value()}}).Increment();
  }
}

void ServerMetrics::ObserveStage(const MapId& map, std::string_view stage,
                                 double seconds) {
  families_->stage_seconds
      .Add({{"map", map.value()}, {"stage", std::string(stage)}},
           StageBuckets())
      .Observe(seconds);
}

void ServerMetrics::ObserveCheckpoint(double seconds) {
  families_->checkpoint_hist.Observe(seconds);
}

std::string ServerMetrics::Text() const {
  std::vector<prometheus::MetricFamily> all = registry_->Collect();
  std::vector<prometheus::MetricFamily> state = state_->Collect();
  all.insert(all.end(), state.begin(), state.end());
  return prometheus::TextSerializer().Serialize(all);
}

}  // namespace topomap::server
