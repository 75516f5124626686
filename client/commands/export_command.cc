// `topomap export --map M [--vehicle V [--run R]]
// --format tum|kitti|kitti-times|csv|geojson [--out F]`:
// a vehicle's trajectory or the map's place graph in standard formats
// (client/map_export.h), from GetMapGraph.
#include <fstream>
#include <iostream>
#include <memory>

#include "absl/strings/str_cat.h"
#include "client/commands/console.h"
#include "client/map_export.h"

namespace topomap::client {

void AddExportCommand(CLI::App& app, Console* console) {
  struct Flags {
    std::string map, vehicle, format, out;
    int64_t run = -1;
  };
  auto f = std::make_shared<Flags>();
  CLI::App* cmd = app.add_subcommand(
      "export",
      "Write a vehicle's trajectory (tum, kitti, csv) or the map's places "
      "and edges (geojson), in map metres");
  cmd->add_option("--map", f->map, "Map id")->required();
  cmd->add_option("--vehicle", f->vehicle,
                  "Vehicle whose trajectory to write (tum, kitti, csv)");
  cmd->add_option("--format", f->format,
                  "tum: `timestamp tx ty tz qx qy qz qw` of the placed "
                  "frames, with their capture times; kitti: 3x4 pose "
                  "matrices of the placed frames; kitti-times: their "
                  "times.txt (seconds since the first); csv: every frame's "
                  "corrected and odometry pose, capture time and run; "
                  "geojson: places and edges")
      ->required()
      ->check(CLI::IsMember({"tum", "kitti", "kitti-times", "csv", "geojson"}));
  cmd->add_option(
         "--run", f->run,
         "Only the frames of this run of the vehicle (tum, kitti, kitti-times, "
         "csv); -1 = every run")
      ->capture_default_str();
  cmd->add_option("--out", f->out, "File to write; unset = stdout");
  cmd->callback([console, f] {
    const bool trajectory = f->format != "geojson";
    if (trajectory && f->vehicle.empty()) {
      console->exit_code = console->Fail(absl::InvalidArgumentError(
          absl::StrCat("--vehicle: --format ", f->format,
                       " writes one vehicle's trajectory; give --vehicle")));
      return;
    }
    auto client = console->Connect();
    if (!client) return;
    auto graph =
        client->GetMapGraph(f->map, /*include_trajectories=*/trajectory);
    if (!graph.ok()) {
      console->exit_code = console->Fail(graph.status());
      return;
    }
    std::string text;
    if (trajectory) {
      auto found = FindTrack(*graph, f->map, f->vehicle);
      if (!found.ok()) {
        console->exit_code = console->Fail(found.status());
        return;
      }
      const v1::VehicleTrack* track = *found;
      v1::VehicleTrack one_run;
      if (f->run >= 0) {
        absl::StatusOr<v1::VehicleTrack> r = TrackOfRun(*track, f->run);
        if (!r.ok()) {
          console->exit_code = console->Fail(r.status());
          return;
        }
        one_run = *std::move(r);
        track = &one_run;
      }
      text = f->format == "csv"           ? TrajectoryCsv(*track)
             : f->format == "tum"         ? TrajectoryTum(*track)
             : f->format == "kitti-times" ? TrajectoryKittiTimes(*track)
                                          : TrajectoryKitti(*track);
    } else {
      // The collection names the map's world frame.
      auto described = client->DescribeMap(f->map);
      if (!described.ok()) {
        console->exit_code = console->Fail(described.status());
        return;
      }
      text = MapGeoJson(f->map, *graph, described->options().world_frame());
    }
    if (f->out.empty()) {
      std::cout << text;
      return;
    }
    std::ofstream file(f->out, std::ios::binary);
    file << text;
    file.close();
    if (!file) {
      console->exit_code = console->Fail(
          absl::UnavailableError(absl::StrCat("cannot write ", f->out)));
      return;
    }
    if (!console->json) {
      std::cout << "wrote " << f->format << " of " << f->map
                << (trajectory ? " / " + f->vehicle : std::string()) << " to "
                << f->out << "\n";
    }
  });
}

}  // namespace topomap::client
