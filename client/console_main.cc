// `topomap`: the operator's console. See `topomap --help` and each
// command's --help; client/commands/ holds one file per command.
#include <CLI/CLI.hpp>

#include "client/commands/console.h"

int main(int argc, char** argv) {
  topomap::client::Console console;
  CLI::App app{"topomap: the operator's console for topomapd"};
  app.require_subcommand(1);
  app.add_option("--server", console.options.server, "topomapd HOST:PORT")
      ->envname("TOPOMAP_SERVER")
      ->capture_default_str();
  app.add_option("--token", console.options.token, "Bearer token")
      ->envname("TOPOMAP_TOKEN");
  app.add_option("--tls-ca", console.options.tls_ca_file,
                 "CA certificate (PEM) of a TLS server; unset = plaintext")
      ->check(CLI::ExistingFile);
  int deadline_s = 30;
  app.add_option("--deadline", deadline_s, "Seconds per call")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_flag("--json", console.json, "Machine-readable output");
  app.parse_complete_callback(
      [&] { console.options.deadline = std::chrono::seconds(deadline_s); });
  topomap::client::AddMapsCommands(app, &console);
  topomap::client::AddSensorsCommands(app, &console);
  topomap::client::AddIngestCommand(app, &console);
  topomap::client::AddLocalizeCommand(app, &console);
  topomap::client::AddPathCommand(app, &console);
  topomap::client::AddRenderCommand(app, &console);
  topomap::client::AddWatchCommand(app, &console);
  topomap::client::AddBackupCommand(app, &console);
  topomap::client::AddHealthCommand(app, &console);
  CLI11_PARSE(app, argc, argv);
  return console.exit_code;
}
