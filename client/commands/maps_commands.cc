// `topomap maps list|create|info|delete` and `topomap sensors add`.
#include <iostream>
#include <memory>

#include "absl/strings/str_format.h"
#include "client/commands/console.h"

namespace topomap::client {
namespace {

// Flags describing one sensor, shared by `maps create` and `sensors add`.
struct SensorFlags {
  std::string id = "cam";
  std::string kind = "camera";
  int dimension = 128;
  double trust = 1.0;
  int width = 320, height = 240;
  double mpp = 0.005;  // metres per pixel; 0 = use fx and altitude
  double fx = 0, altitude = 0;
  // The sensor's self-organising map (SensorSpec.gcs); sent only when given,
  // so the server's defaults for the kind apply otherwise. The server
  // validates them (one set of rules, its messages name the field).
  int gcs_lambda = 0, gcs_max_nodes = 0;
  double gcs_insertion_distance = 0;
  CLI::Option* gcs_lambda_opt = nullptr;
  CLI::Option* gcs_max_nodes_opt = nullptr;
  CLI::Option* gcs_insertion_distance_opt = nullptr;

  void Add(CLI::App* cmd, const std::string& prefix) {
    cmd->add_option("--" + prefix + "id", id, "Sensor id")
        ->capture_default_str();
    cmd->add_option("--" + prefix + "kind", kind,
                    "camera (JPEG/PNG frames or 128-D SIFT; drives the "
                    "odometry) | descriptors (any other sensor)")
        ->check(CLI::IsMember({"camera", "descriptors"}))
        ->capture_default_str();
    cmd->add_option("--" + prefix + "dim", dimension,
                    "Descriptor length of a descriptors sensor, 1..4096 (a "
                    "camera is always 128)")
        ->capture_default_str();
    cmd->add_option("--" + prefix + "trust", trust,
                    "Fusion trust z in (0, 1]: how much this sensor's "
                    "position estimate counts")
        ->capture_default_str();
    cmd->add_option("--" + prefix + "width", width,
                    "Camera image width, px (frames must be this size)")
        ->capture_default_str();
    cmd->add_option("--" + prefix + "height", height, "Camera image height, px")
        ->capture_default_str();
    cmd->add_option("--" + prefix + "mpp", mpp,
                    "Camera ground metres per pixel; 0 = --" + prefix +
                        "altitude / --" + prefix + "fx")
        ->capture_default_str();
    cmd->add_option("--" + prefix + "fx", fx,
                    "Camera focal length, px (unset = the image width)");
    cmd->add_option("--" + prefix + "altitude", altitude,
                    "Camera height above the floor, metres (for --" + prefix +
                        "mpp 0; a frame's own altitude overrides it)");
    gcs_insertion_distance_opt = cmd->add_option(
        "--gcs-insertion-distance", gcs_insertion_distance,
        "GCS: a descriptor farther than this from its best cell becomes a "
        "new cell (SIFT units; larger = fewer nodes); 0 = never. Unset = "
        "the server's default (camera 200, descriptors 0)");
    gcs_lambda_opt = cmd->add_option(
        "--gcs-lambda", gcs_lambda,
        "GCS: insert a cell every this many descriptors (Fritzke's lambda); "
        "0 = never. Unset = the server's default (camera 0, descriptors "
        "100)");
    gcs_max_nodes_opt = cmd->add_option(
        "--gcs-max-nodes", gcs_max_nodes,
        "GCS: most cells of this sensor's map, >= 3 (the worst cell is "
        "deleted to make room); 0 = no cap (the default)");
  }

  v1::SensorSpec Spec() const {
    v1::SensorSpec s;
    s.set_sensor_id(id);
    s.set_trust(trust);
    if (kind == "camera") {
      s.set_kind(v1::SENSOR_KIND_CAMERA);
      s.set_descriptor_dimension(128);
      v1::CameraModel* c = s.mutable_camera();
      c->set_width(width);
      c->set_height(height);
      // Without a focal length the camera is an ideal pinhole whose ground
      // footprint is given by mpp alone; fx only matters for altitude.
      c->set_fx(fx > 0 ? fx : width);
      c->set_fy(fx > 0 ? fx : width);
      c->set_cx(width / 2.0);
      c->set_cy(height / 2.0);
      c->set_altitude_m(altitude);
      c->set_metres_per_pixel(mpp);
    } else {
      s.set_kind(v1::SENSOR_KIND_DESCRIPTORS);
      s.set_descriptor_dimension(dimension);
    }
    auto given = [](const CLI::Option* o) { return o && o->count() > 0; };
    if (given(gcs_insertion_distance_opt)) {
      s.mutable_gcs()->set_insertion_distance(gcs_insertion_distance);
    }
    if (given(gcs_lambda_opt)) s.mutable_gcs()->set_lambda(gcs_lambda);
    if (given(gcs_max_nodes_opt)) {
      s.mutable_gcs()->set_max_nodes(gcs_max_nodes);
    }
    return s;
  }
};

void PrintDescription(const v1::MapDescription& d) {
  std::cout << absl::StrFormat(
      "map %s: %d nodes, %d places, %d place edges, %d frames\n", d.map_id(),
      d.nodes(), d.places(), d.place_edges(), d.frames());
  // The image frame (x right, y down) is every map's default and not
  // printed; an ENU map says so, as every pose of it is given in ENU.
  if (d.options().world_frame() == v1::WORLD_FRAME_ENU) {
    std::cout << "  world frame ENU: x east, y north, heading "
                 "counter-clockwise from east (REP-103)\n";
  }
  const v1::LoopClosureDescription& l = d.loop_closure();
  if (l.loop_constraints() > 0) {
    std::cout << absl::StrFormat(
        "  loops: %d loop edges, %d optimisations; the last at frame %d over "
        "%d places kept %d loops and rejected %d (cost %.3g, %.0f ms)\n",
        l.loop_constraints(), l.optimizations(), l.last_frame(),
        l.places_optimized(), l.loops_accepted(), l.loops_rejected(),
        l.final_cost(), 1e3 * l.solve_seconds());
  }
  for (const auto& s : d.sensors()) {
    std::cout << absl::StrFormat(
        "  sensor %-10s %-11s dim %-4d trust %.2f nodes %d\n",
        s.spec().sensor_id(),
        s.spec().kind() == v1::SENSOR_KIND_CAMERA ? "camera" : "descriptors",
        s.spec().descriptor_dimension(), s.spec().trust(), s.nodes());
    const v1::GcsSpec& g = s.spec().gcs();
    std::cout << absl::StrFormat(
        "    gcs insertion_distance %g lambda %d max_nodes %d%s\n",
        g.insertion_distance(), g.lambda(), g.max_nodes(),
        g.max_nodes() == 0 ? " (no cap)" : "");
  }
  for (const auto& v : d.vehicles()) {
    std::cout << absl::StrFormat(
        "  vehicle %-10s %s %-11s pose (%.3f, %.3f, %.3f) frames %d last seq "
        "%d\n",
        v.vehicle_id(), v.placed() ? "placed  " : "unplaced",
        TrackingStateName(v.tracking_state()), Shown(v.pose().x()),
        Shown(v.pose().y()), Shown(v.pose().heading()), v.frames(),
        v.last_sequence());
  }
}

}  // namespace

void AddMapsCommands(CLI::App& app, Console* console) {
  CLI::App* maps =
      app.add_subcommand("maps", "List, create, describe and delete maps");
  maps->require_subcommand(1);

  maps->add_subcommand("list", "The ids of every map")->callback([console] {
    auto client = console->Connect();
    if (!client) return;
    auto ids = client->ListMaps();
    if (!ids.ok()) {
      console->exit_code = console->Fail(ids.status());
      return;
    }
    if (console->json) {
      v1::ListMapsResponse r;
      for (const auto& id : *ids) r.add_map_ids(id);
      console->PrintJson(r);
    } else {
      for (const auto& id : *ids) std::cout << id << "\n";
    }
  });

  struct CreateFlags {
    std::string map;
    bool no_sensor = false;
    SensorFlags sensor;
    double place_distance = -1;
    std::string world_frame = "image";
  };
  auto cf = std::make_shared<CreateFlags>();
  CLI::App* create = maps->add_subcommand(
      "create", "Create a map, by default with one camera sensor 'cam'");
  create->add_option("MAP", cf->map, "Map id")->required();
  create->add_flag("--no-sensor", cf->no_sensor, "Create without sensors");
  cf->sensor.Add(create, "sensor-");
  create->add_option("--place-distance", cf->place_distance,
                     "Add a place each time a vehicle moved this many "
                     "metres; unset = the server's default (0.25)");
  create
      ->add_option("--world-frame", cf->world_frame,
                   "The frame of every pose and position of the map: image "
                   "(x right, y down, the default) or enu (x east, y north, "
                   "heading counter-clockwise; ROS REP-103)")
      ->check(CLI::IsMember({"image", "enu"}));
  create->callback([console, cf] {
    auto client = console->Connect();
    if (!client) return;
    v1::CreateMapRequest req;
    req.set_map_id(cf->map);
    if (!cf->no_sensor) *req.add_sensors() = cf->sensor.Spec();
    if (cf->place_distance >= 0) {
      req.mutable_options()->set_place_distance_m(cf->place_distance);
    }
    req.mutable_options()->set_world_frame(
        cf->world_frame == "enu" ? v1::WORLD_FRAME_ENU : v1::WORLD_FRAME_IMAGE);
    auto d = client->CreateMap(req);
    if (!d.ok()) {
      console->exit_code = console->Fail(d.status());
      return;
    }
    if (console->json) {
      console->PrintJson(*d);
    } else {
      std::cout << "created ";
      PrintDescription(*d);
    }
  });

  auto map_id = std::make_shared<std::string>();
  CLI::App* info = maps->add_subcommand(
      "info", "Counts, sensors and vehicles (pose, frames, last sequence)");
  info->add_option("MAP", *map_id, "Map id")->required();
  info->callback([console, map_id] {
    auto client = console->Connect();
    if (!client) return;
    auto d = client->DescribeMap(*map_id);
    if (!d.ok()) {
      console->exit_code = console->Fail(d.status());
      return;
    }
    if (console->json) {
      console->PrintJson(*d);
    } else {
      PrintDescription(*d);
    }
  });

  auto del_id = std::make_shared<std::string>();
  CLI::App* del = maps->add_subcommand(
      "delete", "Delete a map and everything in it (cannot be undone)");
  del->add_option("MAP", *del_id, "Map id")->required();
  del->callback([console, del_id] {
    auto client = console->Connect();
    if (!client) return;
    absl::Status s = client->DeleteMap(*del_id);
    if (!s.ok()) {
      console->exit_code = console->Fail(s);
      return;
    }
    if (console->json) {
      console->PrintJsonObject({{"deleted", *del_id}});
    } else {
      std::cout << "deleted " << *del_id << "\n";
    }
  });
}

void AddSensorsCommands(CLI::App& app, Console* console) {
  CLI::App* sensors = app.add_subcommand("sensors", "Add sensors to a map");
  sensors->require_subcommand(1);
  struct AddFlags {
    std::string map;
    SensorFlags sensor;
  };
  auto f = std::make_shared<AddFlags>();
  CLI::App* add = sensors->add_subcommand(
      "add", "Add a sensor (with its own self-organising map) to a map");
  add->add_option("--map", f->map, "Map id")->required();
  f->sensor.Add(add, "");
  add->callback([console, f] {
    auto client = console->Connect();
    if (!client) return;
    absl::Status s = client->AddSensor(f->map, f->sensor.Spec());
    if (!s.ok()) {
      console->exit_code = console->Fail(s);
      return;
    }
    if (console->json) {
      console->PrintJson(f->sensor.Spec());
    } else {
      std::cout << "added sensor " << f->sensor.id << " to " << f->map << "\n";
    }
  });
}

}  // namespace topomap::client
