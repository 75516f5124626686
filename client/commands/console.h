#ifndef TOPOMAP_CLIENT_COMMANDS_CONSOLE_H_
#define TOPOMAP_CLIENT_COMMANDS_CONSOLE_H_

#include <CLI/CLI.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/topomap_client.h"
#include "google/protobuf/message.h"

namespace topomap::client {

// State shared by every console command: the global flags and the exit
// code the chosen command's callback leaves. One per process; commands run
// on the main thread.
struct Console {
  ClientOptions options;
  bool json = false;
  int exit_code = 0;

  // A client for the global flags; prints the error and returns null.
  std::unique_ptr<TopomapClient> Connect();
  // Prints `status` on stderr ("error: CODE: message") and returns 1.
  int Fail(const absl::Status& status) const;
  // One proto message as a single line of JSON on stdout.
  void PrintJson(const google::protobuf::Message& message) const;
  // One JSON object the console made itself (JsonLine) on stdout.
  void PrintJsonObject(const nlohmann::ordered_json& object) const;
};

// `object` as one line of JSON ending in '\n'. Every JSON the console
// prints besides proto messages is built as an nlohmann object and written
// by this, never by pasting strings, so names holding quotes, backslashes
// or control characters are escaped. Non-ASCII UTF-8 is kept as it is;
// bytes that are not UTF-8 (a file name may hold any) become U+FFFD, so the
// line is always valid JSON. Keys keep their insertion order.
std::string JsonLine(const nlohmann::ordered_json& object);

// Each adds its subcommand(s) to `app`; the callbacks set console->exit_code.
void AddMapsCommands(CLI::App& app, Console* console);
void AddSensorsCommands(CLI::App& app, Console* console);
void AddIngestCommand(CLI::App& app, Console* console);
void AddLocalizeCommand(CLI::App& app, Console* console);
void AddPathCommand(CLI::App& app, Console* console);
void AddRenderCommand(CLI::App& app, Console* console);
void AddWatchCommand(CLI::App& app, Console* console);
void AddBackupCommand(CLI::App& app, Console* console);
void AddHealthCommand(CLI::App& app, Console* console);
void AddExportCommand(CLI::App& app, Console* console);

// `v` to be printed with three decimals (poses, metres): 0 where it would
// print as -0.000 (a coordinate a hair below zero), so that no console
// line shows a negative zero; any other value as it is.
double Shown(double v);

// The whole file, or NotFound.
absl::StatusOr<std::string> ReadFileBytes(const std::string& path);

// Parses a path endpoint: "place:N", "X,Y" (metres), "vehicle:NAME" or
// "image:PATH" (observed by camera sensor `sensor_id`).
absl::StatusOr<v1::PathEndpoint> ParseEndpoint(const std::string& text,
                                               const std::string& sensor_id);

// A vehicle's tracking state as the console prints it ("tracking",
// "coasting", "lost", "relocalised").
const char* TrackingStateName(v1::TrackingState state);

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_COMMANDS_CONSOLE_H_
