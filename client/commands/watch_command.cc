// `topomap watch --map M`: prints every committed change as it happens.
#include <iostream>
#include <memory>

#include "absl/strings/str_format.h"
#include "client/commands/console.h"

namespace topomap::client {

void AddWatchCommand(CLI::App& app, Console* console) {
  struct Flags {
    std::string map;
    int64_t count = 0;
  };
  auto f = std::make_shared<Flags>();
  CLI::App* cmd = app.add_subcommand(
      "watch", "Print a map's changes and vehicle poses as they are committed");
  cmd->footer(
      "One line per committed frame, until Ctrl-C, --count or the map's\n"
      "deletion:\n"
      "  VEHICLE seq N placed|unplaced STATE pose (X, Y, HEADING) nodes +ADDED "
      "-REMOVED [place ID]\n"
      "With --json, one MapChange (proto/topomap/v1/topomap.proto) per line.");
  cmd->add_option("--map", f->map, "Map id")->required();
  cmd->add_option("--count", f->count,
                  "Stop after this many changes; 0 = never")
      ->capture_default_str();
  cmd->callback([console, f] {
    auto client = console->Connect();
    if (!client) return;
    int64_t seen = 0;
    absl::Status s = client->Watch(f->map, [&](const v1::MapChange& c) {
      if (console->json) {
        console->PrintJson(c);
      } else if (c.map_deleted()) {
        std::cout << "map " << c.map_id() << " deleted\n";
      } else {
        std::cout << absl::StrFormat(
            "%s run %d seq %d %s %s pose (%.3f, %.3f, %.3f) nodes +%d "
            "-%d%s\n",
            c.vehicle_id(), c.run(), c.sequence(),
            c.placed() ? "placed" : "unplaced",
            TrackingStateName(c.tracking_state()), Shown(c.vehicle_pose().x()),
            Shown(c.vehicle_pose().y()), Shown(c.vehicle_pose().heading()),
            c.nodes_added_size(), c.nodes_removed_size(),
            c.has_place_added()
                ? absl::StrCat(" place ", c.place_added().place_id())
                : "");
      }
      std::cout.flush();  // a pipe reader wants each line when it happens
      return f->count <= 0 || ++seen < f->count;
    });
    if (!s.ok()) console->exit_code = console->Fail(s);
  });
}

}  // namespace topomap::client
