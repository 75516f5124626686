#ifndef TOPOMAP_SERVER_LOG_SAFE_H_
#define TOPOMAP_SERVER_LOG_SAFE_H_

#include <cstddef>
#include <string>

#include "absl/strings/string_view.h"

namespace topomap::server {

// What a client sent, made fit for one log line: printable ASCII stays,
// a backslash becomes "\\", every other byte (newline, escape sequences,
// NUL, non-ASCII) becomes "\xHH", and anything beyond `max_bytes` of the
// input is cut, with "...(+N bytes)" saying how much. So a client can
// neither forge a line nor flood the log. Thread-safe (a pure function).
std::string LogSafe(absl::string_view text, size_t max_bytes = 128);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_LOG_SAFE_H_
