#include "server/inspection_service.h"

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "server/call_scope.h"

namespace topomap::server {
namespace {

// The map as the console sees it, copied under the shared lock.
struct GraphCopy {
  std::vector<v1::PlaceMsg> places;
  std::vector<v1::PlaceEdgeMsg> edges;
  std::vector<v1::GcsNodeMsg> nodes;
  std::vector<v1::VehicleTrack> vehicles;
};

void CopyGraph(const engine::MapState& state, bool trajectories,
               GraphCopy* out) {
  // Every pose in the map's API frame (MapOptions.world_frame).
  const engine::ApiFrame frame = state.options().api_frame;
  const map::PlaceGraph& g = state.places();
  out->places.resize(g.size());
  for (int slot = 0; slot < g.size(); ++slot) {
    const PlaceId id = g.IdAt(slot);
    PlaceToProto(*g.place(id), frame, &out->places[slot]);
    if (std::optional<double> sigma = state.loops().PositionSigma(id)) {
      out->places[slot].set_position_sigma_m(*sigma);
    }
  }
  std::sort(
      out->places.begin(), out->places.end(),
      [](const auto& a, const auto& b) { return a.place_id() < b.place_id(); });
  for (const map::PlaceEdge& e : g.edges()) {
    EdgeToProto(e, &out->edges.emplace_back());
  }
  // The pose graph's loop constraints, as edges of their own kind.
  for (const auto& c : state.loops().state().constraints) {
    if (c.kind != optimization::ConstraintKind::kLoop) continue;
    const map::Place* a = g.place(c.from);
    const map::Place* b = g.place(c.to);
    if (a == nullptr || b == nullptr) continue;
    v1::PlaceEdgeMsg& m = out->edges.emplace_back();
    m.set_a(c.from.value());
    m.set_b(c.to.value());
    m.set_weight(Distance(a->pose, b->pose));
    m.set_kind(v1::EDGE_KIND_LOOP);
  }
  for (const auto& sensor : state.sensors()) {
    // ForEachNode, not ExportState: prototypes are not copied.
    sensor->gcs.ForEachNode([&](const gcs::Node& n) {
      v1::GcsNodeMsg& m = out->nodes.emplace_back();
      m.set_sensor_id(sensor->config.id.value());
      m.set_node_id(n.id.value());
      PointToProto(n.position.cast<double>(), frame, m.mutable_position());
      for (NodeId nb : n.neighbours) m.add_neighbours(nb.value());
    });
  }
  for (const auto& [id, v] : state.vehicles()) {
    v1::VehicleTrack& t = out->vehicles.emplace_back();
    VehicleToProto(v.Info(), frame, t.mutable_vehicle());
    if (!trajectories) continue;
    for (const engine::IngestResult& r : v.frames) {
      v1::TrajectoryPoint* p = t.add_trajectory();
      p->set_sequence(r.sequence);
      p->set_run(r.run);
      p->set_timestamp_us(r.timestamp_us);
      PoseToProto(r.odometry_pose, frame, p->mutable_odometry_pose());
      PoseToProto(r.corrected_pose, frame, p->mutable_corrected_pose());
      p->set_placed(r.placed);
    }
  }
}

}  // namespace

grpc::Status InspectionService::GetMapGraph(
    grpc::ServerContext* context, const v1::GetMapGraphRequest* request,
    grpc::ServerWriter<v1::MapGraphPage>* writer) {
  CallScope call(ctx_, context, "GetMapGraph", Access::kRead);
  call.set_map(request->map_id());
  std::unique_ptr<StreamLimiter::Slot> slot;  // a slow reader holds a thread
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_RETURN_IF_ERROR(call.OpenStream(&slot));
    if (request->page_size() < 0 || request->page_size() > 10000) {
      return absl::InvalidArgumentError("page_size: must be in [0, 10000]");
    }
    const size_t page_size =
        request->page_size() == 0 ? 1000 : request->page_size();
    GraphCopy copy;
    TOPOMAP_RETURN_IF_ERROR(ctx_.engine->Read(
        MapId(request->map_id()), [&](const engine::MapState& state) {
          CopyGraph(state, request->include_trajectories(), &copy);
        }));
    // Items go out in order (places, edges, nodes, vehicles); a vehicle's
    // trajectory counts as one item per point so pages stay bounded.
    v1::MapGraphPage page;
    size_t items = 0;
    int page_no = 0;
    auto flush = [&](bool last) -> absl::Status {
      page.set_page(page_no++);
      page.set_last(last);
      if (!writer->Write(page)) {
        return absl::CancelledError("client went away");
      }
      page.Clear();
      items = 0;
      return absl::OkStatus();
    };
    auto add = [&](size_t weight) -> absl::Status {
      if (items > 0 && items + weight > page_size) {
        TOPOMAP_RETURN_IF_ERROR(flush(false));
      }
      items += weight;
      return absl::OkStatus();
    };
    for (auto& p : copy.places) {
      TOPOMAP_RETURN_IF_ERROR(add(1));
      *page.add_places() = std::move(p);
    }
    for (auto& e : copy.edges) {
      TOPOMAP_RETURN_IF_ERROR(add(1));
      *page.add_edges() = std::move(e);
    }
    for (auto& n : copy.nodes) {
      TOPOMAP_RETURN_IF_ERROR(add(1));
      *page.add_nodes() = std::move(n);
    }
    for (auto& v : copy.vehicles) {
      TOPOMAP_RETURN_IF_ERROR(add(1 + v.trajectory_size()));
      *page.add_vehicles() = std::move(v);
    }
    return flush(true);
  };
  return call.Finish(run());
}

grpc::Status InspectionService::WatchMap(
    grpc::ServerContext* context, const v1::WatchMapRequest* request,
    grpc::ServerWriter<v1::MapChange>* writer) {
  CallScope call(ctx_, context, "WatchMap", Access::kRead);
  call.set_map(request->map_id());
  std::unique_ptr<StreamLimiter::Slot> slot;
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_RETURN_IF_ERROR(call.OpenStream(&slot));
    const MapId id(request->map_id());
    // Subscribe before checking the map exists, so no change committed
    // after the check can be missed.
    auto watcher = ctx_.hub->Subscribe(id, request->resync_on_gap());
    struct Unsub {
      WatchHub* hub;
      const MapId& id;
      std::shared_ptr<WatchHub::Watcher> w;
      ~Unsub() { hub->Unsubscribe(id, w); }
    } unsub{ctx_.hub, id, watcher};
    TOPOMAP_RETURN_IF_ERROR(ctx_.engine->Describe(id).status());
    // Headers go out now, so a client knows it is subscribed before the
    // first change arrives.
    writer->SendInitialMetadata();
    v1::MapChange change;
    while (true) {
      switch (watcher->Wait(std::chrono::milliseconds(200), &change)) {
        case WatchHub::Watcher::Next::kChange:
          if (!writer->Write(change)) return absl::CancelledError("gone");
          break;
        case WatchHub::Watcher::Next::kTimeout:
          if (context->IsCancelled()) return absl::CancelledError("cancelled");
          break;
        case WatchHub::Watcher::Next::kClosed:
          return absl::OkStatus();
        case WatchHub::Watcher::Next::kOverflow:
          return absl::ResourceExhaustedError(
              "watcher fell too far behind; re-read the graph and watch again");
        case WatchHub::Watcher::Next::kMoved:
          return absl::UnavailableError(watcher->moved_reason());
      }
    }
  };
  return call.Finish(run());
}

}  // namespace topomap::server
