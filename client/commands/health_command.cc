// `topomap health`: exit code 0 when the server is SERVING, 1 otherwise
// (the compose health check relies on it).
#include <iostream>
#include <memory>

#include "client/commands/console.h"

namespace topomap::client {

void AddHealthCommand(CLI::App& app, Console* console) {
  auto service = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "health",
      "grpc.health.v1 check: SERVING, NOT_SERVING or UNREACHABLE; exit 0 "
      "only when SERVING");
  cmd->add_option("--service", *service,
                  "Service to check, e.g. topomap.v1.MappingService; empty "
                  "= the whole server");
  cmd->callback([console, service] {
    // A health probe must answer quickly, not retry for seconds.
    console->options.max_retries = 0;
    auto client = console->Connect();
    if (!client) return;
    auto s = client->Health(*service);
    const char* name =
        s.ok() ? grpc::health::v1::HealthCheckResponse::ServingStatus_Name(*s)
                     .c_str()
               : "UNREACHABLE";
    if (console->json) {
      console->PrintJsonObject({{"status", name}});
    } else {
      std::cout << name << "\n";
    }
    if (!s.ok()) console->Fail(s.status());
    console->exit_code =
        s.ok() && *s == grpc::health::v1::HealthCheckResponse::SERVING ? 0 : 1;
  });
}

}  // namespace topomap::client
