// `topomap path --from A --to B`: the cheapest path over the place graph.
#include <iostream>
#include <memory>

#include "absl/strings/str_format.h"
#include "client/commands/console.h"

namespace topomap::client {

void AddPathCommand(CLI::App& app, Console* console) {
  struct Flags {
    std::string map, from, to, algo = "astar", sensor = "cam";
  };
  auto f = std::make_shared<Flags>();
  CLI::App* cmd = app.add_subcommand(
      "path", "Plan the cheapest path over a map's place graph");
  cmd->add_option("--map", f->map, "Map id")->required();
  cmd->add_option("--from", f->from,
                  "Start: place:N, X,Y (the place nearest to that point, "
                  "metres) or vehicle:NAME (the place nearest its pose)")
      ->required();
  cmd->add_option("--to", f->to,
                  "Goal: place:N, X,Y (metres) or image:PATH (the place "
                  "nearest to where that image localises)")
      ->required();
  cmd->add_option("--algo", f->algo, "dijkstra | astar")
      ->check(CLI::IsMember({"dijkstra", "astar"}))
      ->capture_default_str();
  cmd->add_option("--sensor", f->sensor, "Camera sensor of an image:PATH goal")
      ->capture_default_str();
  cmd->callback([console, f] {
    auto client = console->Connect();
    if (!client) return;
    v1::PlanPathRequest req;
    req.set_map_id(f->map);
    req.set_algorithm(f->algo == "dijkstra" ? v1::PLAN_ALGORITHM_DIJKSTRA
                                            : v1::PLAN_ALGORITHM_ASTAR);
    auto from = ParseEndpoint(f->from, f->sensor);
    auto to = ParseEndpoint(f->to, f->sensor);
    for (const auto* e : {&from, &to}) {
      if (!e->ok()) {
        console->exit_code = console->Fail(e->status());
        return;
      }
    }
    *req.mutable_from() = *from;
    *req.mutable_to() = *to;
    auto r = client->PlanPath(req);
    if (!r.ok()) {
      console->exit_code = console->Fail(r.status());
      return;
    }
    if (console->json) {
      console->PrintJson(*r);
      return;
    }
    std::cout << absl::StrFormat(
        "path of %d places, %.3f m (%s, %d places expanded, %.2f ms):\n",
        r->place_ids_size(), r->cost(), f->algo, r->nodes_expanded(),
        r->seconds() * 1e3);
    for (int i = 0; i < r->place_ids_size(); ++i) {
      std::cout << absl::StrFormat("  place %d at (%.3f, %.3f)\n",
                                   r->place_ids(i), Shown(r->positions(i).x()),
                                   Shown(r->positions(i).y()));
    }
  });
}

}  // namespace topomap::client
