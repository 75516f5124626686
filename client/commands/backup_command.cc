// `topomap backup --map M (--out FILE | --server-name NAME)`.
#include <iostream>
#include <memory>

#include "client/commands/console.h"

namespace topomap::client {

void AddBackupCommand(CLI::App& app, Console* console) {
  struct Flags {
    std::string map, out, server_path;
  };
  auto f = std::make_shared<Flags>();
  CLI::App* cmd =
      app.add_subcommand("backup", "A consistent SQLite snapshot of one map");
  cmd->add_option("--map", f->map, "Map id")->required();
  cmd->footer(
      "Give --out or --server-name. The snapshot is an SQLite database\n"
      "holding only this map.");
  auto* out = cmd->add_option("--out", f->out,
                              "Download the snapshot to this local file");
  auto* sp = cmd->add_option(
      "--server-name", f->server_path,
      "Have the server write it as this file in its --backup-dir");
  out->excludes(sp);
  cmd->callback([console, f] {
    if (f->out.empty() == f->server_path.empty()) {
      console->exit_code = console->Fail(
          absl::InvalidArgumentError("give one of --out or --server-name"));
      return;
    }
    auto client = console->Connect();
    if (!client) return;
    absl::StatusOr<int64_t> bytes =
        f->out.empty() ? client->BackupOnServer(f->map, f->server_path)
                       : client->DownloadBackup(f->map, f->out);
    if (!bytes.ok()) {
      console->exit_code = console->Fail(bytes.status());
      return;
    }
    const std::string& where = f->out.empty() ? f->server_path : f->out;
    if (console->json) {
      console->PrintJsonObject(
          {{"map_id", f->map}, {"path", where}, {"bytes", *bytes}});
    } else {
      std::cout << "backed up " << f->map << " to " << where << " (" << *bytes
                << " bytes)\n";
    }
  });
}

}  // namespace topomap::client
