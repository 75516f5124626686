#include "server/listen_policy.h"

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace topomap::server {

bool IsLoopbackListen(absl::string_view listen) {
  if (absl::StartsWith(listen, "unix:") ||
      absl::StartsWith(listen, "unix-abstract:")) {
    return true;
  }
  const size_t colon = listen.rfind(':');
  absl::string_view host =
      colon == absl::string_view::npos ? listen : listen.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  const std::string h = absl::AsciiStrToLower(host);
  if (h == "localhost" || h == "::1") return true;
  // 127.0.0.0/8: four dotted decimal parts, the first 127.
  if (!absl::StartsWith(h, "127.")) return false;
  int dots = 0;
  for (char c : h) {
    if (c == '.') {
      ++dots;
    } else if (!absl::ascii_isdigit(static_cast<unsigned char>(c))) {
      return false;
    }
  }
  return dots == 3;
}

absl::Status CheckListenPolicy(absl::string_view listen, bool tokens_enabled,
                               bool allow_insecure, absl::string_view flag) {
  if (tokens_enabled || allow_insecure || IsLoopbackListen(listen)) {
    return absl::OkStatus();
  }
  return absl::FailedPreconditionError(absl::StrCat(
      flag, " ", listen,
      " is reachable from the network and no --tokens file is given: "
      "anyone who can connect could read, change and delete every map. "
      "Give --tokens FILE (lines '<token> read|write'), listen on "
      "127.0.0.1, or pass --allow-insecure to serve without tokens anyway"));
}

}  // namespace topomap::server
