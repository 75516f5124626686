// `topomap render --map M --png OUT.png --svg OUT.svg [--from A --to B]`.
#include <fstream>
#include <iostream>
#include <memory>
#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_format.h"
#include "client/commands/console.h"
#include "client/map_renderer.h"

namespace topomap::client {

void AddRenderCommand(CLI::App& app, Console* console) {
  struct Flags {
    std::string map, png, svg, from, to, title, algo = "astar";
    int size = 1000;
    bool cell_links = false;
  };
  auto f = std::make_shared<Flags>();
  CLI::App* cmd = app.add_subcommand(
      "render", "Draw the map (places, edges, nodes, trajectories) to PNG/SVG");
  cmd->add_option("--map", f->map, "Map id")->required();
  cmd->footer("Give --png, --svg or both.");
  cmd->add_option("--png", f->png, "PNG file to write");
  cmd->add_option("--svg", f->svg, "SVG file to write");
  cmd->add_option("--size", f->size, "Longer side of the drawing, pixels")
      ->check(CLI::Range(200, 8000))
      ->capture_default_str();
  cmd->add_option("--title", f->title,
                  "Title above the map (default: the map id and its counts, "
                  "and the path's)");
  cmd->add_flag("--cell-links", f->cell_links,
                "Also draw GCS neighbour links (descriptor-space topology)");
  auto* from = cmd->add_option(
      "--from", f->from,
      "Highlight the planned (A*) path from here: place:N, X,Y or "
      "vehicle:NAME, as in `path`");
  auto* to =
      cmd->add_option("--to", f->to, "... to here: place:N, X,Y or image:PATH");
  from->needs(to);
  to->needs(from);
  cmd->callback([console, f] {
    if (f->png.empty() && f->svg.empty()) {
      console->exit_code =
          console->Fail(absl::InvalidArgumentError("give --png and/or --svg"));
      return;
    }
    auto client = console->Connect();
    if (!client) return;
    // The map's world frame: ENU is drawn north up.
    auto described = client->DescribeMap(f->map);
    if (!described.ok()) {
      console->exit_code = console->Fail(described.status());
      return;
    }
    auto graph = client->GetMapGraph(f->map, /*include_trajectories=*/true);
    if (!graph.ok()) {
      console->exit_code = console->Fail(graph.status());
      return;
    }
    std::unique_ptr<v1::PlanPathResponse> path;
    if (!f->from.empty() && !f->to.empty()) {
      v1::PlanPathRequest req;
      req.set_map_id(f->map);
      auto from = ParseEndpoint(f->from, "cam");
      auto to = ParseEndpoint(f->to, "cam");
      if (!from.ok() || !to.ok()) {
        console->exit_code =
            console->Fail(from.ok() ? to.status() : from.status());
        return;
      }
      *req.mutable_from() = *from;
      *req.mutable_to() = *to;
      auto r = client->PlanPath(req);
      if (!r.ok()) {
        console->exit_code = console->Fail(r.status());
        return;
      }
      path = std::make_unique<v1::PlanPathResponse>(*std::move(r));
    }
    RenderOptions ro;
    ro.size_px = f->size;
    ro.title = f->title;
    if (ro.title.empty()) {
      ro.title = absl::StrFormat("map %s: %d places, %d nodes, %d vehicles",
                                 f->map, graph->places.size(),
                                 graph->nodes.size(), graph->vehicles.size());
      if (path != nullptr) {
        absl::StrAppendFormat(&ro.title, "; path of %d places, %.2f m",
                              path->place_ids_size(), path->cost());
      }
    }
    ro.cell_links = f->cell_links;
    ro.world_frame = described->options().world_frame();
    MapRenderer renderer(ro);
    if (!f->png.empty()) {
      auto img = renderer.RenderPng(*graph, path.get());
      if (!img.ok()) {
        console->exit_code = console->Fail(img.status());
        return;
      }
      bool ok = false;
      try {
        ok = cv::imwrite(f->png, *img);
      } catch (const cv::Exception&) {
        ok = false;
      }
      if (!ok) {
        console->exit_code =
            console->Fail(absl::InternalError("cannot write " + f->png));
        return;
      }
    }
    if (!f->svg.empty()) {
      auto svg = renderer.RenderSvg(*graph, path.get());
      if (!svg.ok()) {
        console->exit_code = console->Fail(svg.status());
        return;
      }
      std::ofstream out(f->svg);
      out << *svg;
      if (!out) {
        console->exit_code =
            console->Fail(absl::InternalError("cannot write " + f->svg));
        return;
      }
    }
    if (console->json) {
      console->PrintJsonObject({{"places", graph->places.size()},
                                {"nodes", graph->nodes.size()},
                                {"vehicles", graph->vehicles.size()}});
    } else {
      std::cout << "rendered " << graph->places.size() << " places, "
                << graph->nodes.size() << " nodes, " << graph->vehicles.size()
                << " vehicles";
      if (!f->png.empty()) std::cout << " to " << f->png;
      if (!f->svg.empty()) std::cout << " and " << f->svg;
      std::cout << "\n";
    }
  });
}

}  // namespace topomap::client
