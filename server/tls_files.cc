#include "server/tls_files.h"

#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace topomap::server {
namespace {

absl::Status Bad(absl::string_view flag, absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat("--", flag, ": ", why));
}

absl::StatusOr<std::string> Slurp(absl::string_view flag,
                                  const std::string& path) {
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(st)) {
    return Bad(flag, absl::StrCat(path, " does not exist"));
  }
  // A folder opens and reads as empty; say what it is instead.
  if (!std::filesystem::is_regular_file(st)) {
    return Bad(flag, absl::StrCat(path, " is not a regular file"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return Bad(flag, absl::StrCat("cannot read ", path));
  std::string text((std::istreambuf_iterator<char>(in)),
                   std::istreambuf_iterator<char>());
  if (in.bad()) return Bad(flag, absl::StrCat("cannot read ", path));
  return text;
}

struct BioFree {
  void operator()(BIO* b) const { BIO_free(b); }
};
struct X509Free {
  void operator()(X509* x) const { X509_free(x); }
};
struct KeyFree {
  void operator()(EVP_PKEY* k) const { EVP_PKEY_free(k); }
};
using Bio = std::unique_ptr<BIO, BioFree>;
using Cert = std::unique_ptr<X509, X509Free>;
using Key = std::unique_ptr<EVP_PKEY, KeyFree>;

Bio MemBio(const std::string& text) {
  return Bio(BIO_new_mem_buf(text.data(), static_cast<int>(text.size())));
}

// Refuses a passphrase instead of prompting on the terminal.
int NoPassphrase(char*, int, int, void*) { return 0; }

absl::StatusOr<Cert> FirstCertificate(absl::string_view flag,
                                      const std::string& path) {
  absl::StatusOr<std::string> text = Slurp(flag, path);
  if (!text.ok()) return text.status();
  Bio bio = MemBio(*text);
  Cert cert(PEM_read_bio_X509(bio.get(), nullptr, NoPassphrase, nullptr));
  ERR_clear_error();
  if (cert == nullptr) {
    return Bad(flag,
               absl::StrCat(path, " is not a PEM file with a certificate"));
  }
  return cert;
}

}  // namespace

absl::Status CheckTlsFiles(const std::string& cert, const std::string& key,
                           const std::string& client_ca) {
  if (cert.empty() != key.empty()) {
    return Bad(cert.empty() ? "tls-key" : "tls-cert",
               "needs both --tls-cert and --tls-key");
  }
  if (!client_ca.empty() && cert.empty()) {
    return Bad("tls-client-ca", "needs --tls-cert and --tls-key");
  }
  if (cert.empty()) return absl::OkStatus();
  absl::StatusOr<Cert> c = FirstCertificate("tls-cert", cert);
  if (!c.ok()) return c.status();
  absl::StatusOr<std::string> key_text = Slurp("tls-key", key);
  if (!key_text.ok()) return key_text.status();
  Bio bio = MemBio(*key_text);
  Key k(PEM_read_bio_PrivateKey(bio.get(), nullptr, NoPassphrase, nullptr));
  ERR_clear_error();
  if (k == nullptr) {
    return Bad("tls-key", absl::StrCat(key,
                                       " is not a PEM file with an unencrypted "
                                       "private key"));
  }
  if (X509_check_private_key(c->get(), k.get()) != 1) {
    ERR_clear_error();
    return Bad("tls-key", absl::StrCat(key,
                                       " is not the key of the "
                                       "certificate in ",
                                       cert));
  }
  if (!client_ca.empty()) {
    absl::StatusOr<Cert> ca = FirstCertificate("tls-client-ca", client_ca);
    if (!ca.ok()) return ca.status();
  }
  return absl::OkStatus();
}

}  // namespace topomap::server
