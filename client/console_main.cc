// `topomap`: the operator's console. See `topomap --help` and each
// command's --help; client/commands/ holds one file per command.
#include <CLI/CLI.hpp>

#include "client/commands/console.h"

int main(int argc, char** argv) {
  topomap::client::Console console;
  CLI::App app{"topomap: the operator's console for topomapd"};
  app.footer(
      "Global options go before the command, e.g.\n"
      "  topomap --server 10.0.0.5:50051 --json maps list\n"
      "Every command has --help; docs/CONSOLE.md has examples.\n"
      "Exit code: 0 on success, 1 when a call failed (the error and its "
      "gRPC code on stderr),\nother values for usage errors.");
  app.require_subcommand(1);
  app.set_version_flag("--version", "topomap " TOPOMAP_VERSION);
  app.add_option("--server", console.options.server, "topomapd HOST:PORT")
      ->envname("TOPOMAP_SERVER")
      ->capture_default_str();
  app.add_option("--token", console.options.token,
                 "Bearer token for a server started with --tokens (sent as "
                 "`authorization: Bearer TOKEN`); unset = none")
      ->envname("TOPOMAP_TOKEN");
  auto* ca = app.add_option("--tls-ca", console.options.tls_ca_file,
                            "PEM CA certificate that signed the server's "
                            "certificate: connect with TLS; unset = plaintext")
                 ->envname("TOPOMAP_TLS_CA")
                 ->check(CLI::ExistingFile);
  app.add_option("--tls-server-name", console.options.tls_server_name,
                 "Name the server's certificate must carry, when it is not "
                 "the host of --server (e.g. 127.0.0.1 vs `server`)")
      ->envname("TOPOMAP_TLS_SERVER_NAME")
      ->needs(ca);
  auto* cert =
      app.add_option("--tls-cert", console.options.tls_cert_file,
                     "PEM client certificate (chain) for mutual TLS, when "
                     "the server runs with --tls-client-ca; needs --tls-key "
                     "and --tls-ca")
          ->check(CLI::ExistingFile);
  auto* key = app.add_option("--tls-key", console.options.tls_key_file,
                             "PEM private key of --tls-cert")
                  ->check(CLI::ExistingFile);
  cert->needs(key)->needs(ca);
  key->needs(cert);
  int deadline_s = 30;
  app.add_option("--deadline", deadline_s,
                 "Seconds allowed for each call (watch has none)")
      ->check(CLI::Range(1, 86400))
      ->capture_default_str();
  app.add_flag("--json", console.json,
               "Machine-readable output: one JSON object per line on stdout");
  app.parse_complete_callback(
      [&] { console.options.deadline = std::chrono::seconds(deadline_s); });
  topomap::client::AddMapsCommands(app, &console);
  topomap::client::AddSensorsCommands(app, &console);
  topomap::client::AddIngestCommand(app, &console);
  topomap::client::AddLocalizeCommand(app, &console);
  topomap::client::AddPathCommand(app, &console);
  topomap::client::AddRenderCommand(app, &console);
  topomap::client::AddExportCommand(app, &console);
  topomap::client::AddWatchCommand(app, &console);
  topomap::client::AddBackupCommand(app, &console);
  topomap::client::AddHealthCommand(app, &console);
  CLI11_PARSE(app, argc, argv);
  return console.exit_code;
}
