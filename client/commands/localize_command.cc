// `topomap localize IMAGE`: where on the map an image was taken.
#include <iostream>
#include <memory>

#include "absl/strings/str_format.h"
#include "client/commands/console.h"

namespace topomap::client {

void AddLocalizeCommand(CLI::App& app, Console* console) {
  struct Flags {
    std::string image, map, sensor = "cam";
  };
  auto f = std::make_shared<Flags>();
  CLI::App* cmd = app.add_subcommand(
      "localize", "Where on a map an image was taken (changes nothing)");
  cmd->footer(
      "Prints the pose (metres, radians), its confidence in [0, 1], the\n"
      "supporting of the candidate matches, the nearest place and the map\n"
      "sigma (how well the map itself is placed there, metres); NOT_FOUND\n"
      "when nothing on the map matches or the map is not placed well\n"
      "enough there. The image must be the camera model's size.");
  cmd->add_option("IMAGE", f->image,
                  "JPEG or PNG file of the camera's image size")
      ->required();
  cmd->add_option("--map", f->map, "Map id")->required();
  cmd->add_option("--sensor", f->sensor, "Camera sensor id")
      ->capture_default_str();
  cmd->callback([console, f] {
    auto client = console->Connect();
    if (!client) return;
    auto bytes = ReadFileBytes(f->image);
    if (!bytes.ok()) {
      console->exit_code = console->Fail(bytes.status());
      return;
    }
    auto r = client->LocalizeImage(f->map, f->sensor, *std::move(bytes));
    if (!r.ok()) {
      console->exit_code = console->Fail(r.status());
      return;
    }
    if (console->json) {
      console->PrintJson(*r);
      return;
    }
    std::cout << absl::StrFormat(
        "pose x %.3f m  y %.3f m  heading %.3f rad  confidence %.2f  "
        "(%d of %d matches)  nearest place %d  map sigma %.3f m\n",
        Shown(r->pose().x()), Shown(r->pose().y()), Shown(r->pose().heading()),
        r->confidence(), r->supporting_matches(), r->candidate_matches(),
        r->nearest_place_id(), r->map_position_sigma_m());
  });
}

}  // namespace topomap::client
