#include "server/token_authorizer.h"

#include <fstream>
#include <sstream>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace topomap::server {

absl::StatusOr<TokenAuthorizer> TokenAuthorizer::FromFile(
    const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  std::stringstream text;
  text << in.rdbuf();
  absl::StatusOr<TokenAuthorizer> a = FromText(text.str());
  if (!a.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", a.status().message()));
  }
  return a;
}

absl::StatusOr<TokenAuthorizer> TokenAuthorizer::FromText(
    std::string_view text_in) {
  // Debian's Abseil has its own string_view type.
  const absl::string_view text(text_in.data(), text_in.size());
  TokenAuthorizer a;
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    std::vector<absl::string_view> parts =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (parts.size() != 2) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_no, ": expected '<token> read|write'"));
    }
    Access access;
    if (parts[1] == "read") {
      access = Access::kRead;
    } else if (parts[1] == "write") {
      access = Access::kWrite;
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_no, ": access must be 'read' or 'write'"));
    }
    if (!a.tokens_.emplace(std::string(parts[0]), access).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_no, ": duplicate token"));
    }
  }
  if (a.tokens_.empty()) {
    return absl::InvalidArgumentError("no tokens in the file");
  }
  return a;
}

absl::Status TokenAuthorizer::Check(
    std::optional<std::string_view> authorization, Access needed) const {
  if (!enabled()) return absl::OkStatus();
  if (!authorization.has_value()) {
    return absl::UnauthenticatedError("missing 'authorization' metadata");
  }
  constexpr std::string_view kPrefix = "Bearer ";
  if (authorization->substr(0, kPrefix.size()) != kPrefix) {
    return absl::UnauthenticatedError(
        "'authorization' must be 'Bearer <token>'");
  }
  // Never echo the token back.
  auto it = tokens_.find(authorization->substr(kPrefix.size()));
  if (it == tokens_.end()) return absl::UnauthenticatedError("unknown token");
  if (needed == Access::kWrite && it->second != Access::kWrite) {
    return absl::PermissionDeniedError("this token may only read");
  }
  return absl::OkStatus();
}

}  // namespace topomap::server
