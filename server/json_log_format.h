#ifndef TOPOMAP_SERVER_JSON_LOG_FORMAT_H_
#define TOPOMAP_SERVER_JSON_LOG_FORMAT_H_

#include "spdlog/logger.h"

namespace topomap::server {

// --log-format json: every line of `logger` becomes one JSON object,
//   {"time":"2026-12-17T10:00:00.123Z","level":"info","logger":"topomapd",
//    "thread":1234,"msg":"..."}
// with the time in UTC and the message escaped as a JSON string (quotes,
// backslashes, control characters), so that a log shipper can parse every
// line whatever a map name holds.
void UseJsonLogFormat(spdlog::logger& logger);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_JSON_LOG_FORMAT_H_
