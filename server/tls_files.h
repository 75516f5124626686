#ifndef TOPOMAP_SERVER_TLS_FILES_H_
#define TOPOMAP_SERVER_TLS_FILES_H_

#include <string>

#include "absl/status/status.h"

namespace topomap::server {

// Checks the PEM files of --tls-cert, --tls-key and --tls-client-ca (empty
// = not given) before gRPC sees them, so that a wrong path, a swapped or
// garbled file, or a key of another certificate stops the start with a
// message naming the flag. gRPC itself would only fail to build the server
// ("cannot listen"). Parsed with OpenSSL, which gRPC uses too.
//
// InvalidArgument "--<flag>: <why>" for: a file that does not exist, is not
// a regular file or cannot be read; a certificate file without a PEM
// certificate; a key file without an unencrypted PEM private key (gRPC
// cannot ask for a passphrase); a key that does not belong to the first
// certificate of --tls-cert. Validity dates are not checked: a vehicle
// without a real-time clock may boot in 1970.
//
// Thread-safe.
absl::Status CheckTlsFiles(const std::string& cert, const std::string& key,
                           const std::string& client_ca);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_TLS_FILES_H_
