#ifndef TOPOMAP_SERVER_TOKEN_AUTHORIZER_H_
#define TOPOMAP_SERVER_TOKEN_AUTHORIZER_H_

#include <map>
#include <optional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace topomap::server {

// What an rpc needs: reading a map, or changing one.
enum class Access { kRead, kWrite };

// Bearer-token authorisation checked by each handler from the call's
// `authorization` metadata. It deliberately is not a grpc
// AuthMetadataProcessor: gRPC 1.51 aborts the process when one is installed
// on insecure credentials, and tokens must work with and without TLS.
//
// Immutable after construction; Check() is thread-safe.
class TokenAuthorizer {
 public:
  // Every call allowed (no tokens file).
  TokenAuthorizer() = default;

  // Parses a tokens file: one `<token> read|write` per line; blank lines and
  // lines starting with '#' are ignored. InvalidArgument naming the line for
  // anything else (an empty file, a duplicate token, an unknown access),
  // NotFound if the file cannot be read.
  static absl::StatusOr<TokenAuthorizer> FromFile(const std::string& path);
  static absl::StatusOr<TokenAuthorizer> FromText(std::string_view text);

  bool enabled() const { return !tokens_.empty(); }

  // `authorization` is the metadata value, if any ("Bearer <token>").
  // OK when disabled; Unauthenticated for a missing, malformed or unknown
  // token; PermissionDenied for a read-only token asking for kWrite.
  absl::Status Check(std::optional<std::string_view> authorization,
                     Access needed) const;

 private:
  std::map<std::string, Access, std::less<>> tokens_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_TOKEN_AUTHORIZER_H_
