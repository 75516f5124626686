// TLS and mutual TLS (--tls-cert, --tls-key, --tls-client-ca): who can
// connect, that tokens are still enforced over TLS, and that bad TLS flags
// stop the start with exit code 2. The certificates are made with the
// openssl command line into a temporary folder, once for the suite.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Runs a shell command quietly; true when it exited 0.
bool Sh(const std::string& cmd) {
  return std::system((cmd + " >/dev/null 2>&1").c_str()) == 0;
}

// Certificates for the suite: a CA, a server certificate for 127.0.0.1 and
// localhost signed by it, a client certificate signed by it, and a second
// CA with a client certificate of its own (trusted by nobody here).
class Pki {
 public:
  static const Pki& Get() { return *Instance(); }
  // Removes the folder (end of the suite).
  static void Remove() {
    std::error_code ec;
    std::filesystem::remove_all(Instance()->dir_, ec);
  }
  bool ok() const { return ok_; }
  std::string Path(const std::string& name) const { return dir_ + "/" + name; }
  std::string Pem(const std::string& name) const {
    return ReadFile(Path(name));
  }

 private:
  static Pki* Instance() {
    static Pki* pki = new Pki();
    return pki;
  }
  Pki() {
    char tmpl[] = "/tmp/topomap-pki-XXXXXX";
    if (mkdtemp(tmpl) == nullptr) return;
    dir_ = tmpl;
    const std::string d = dir_;
    const std::string key =
        " -newkey ec -pkeyopt ec_paramgen_curve:prime256v1"
        " -nodes ";
    std::ofstream(d + "/server.ext")
        << "basicConstraints=CA:FALSE\n"
           "subjectAltName=IP:127.0.0.1,DNS:localhost\n"
           "extendedKeyUsage=serverAuth\n";
    std::ofstream(d + "/client.ext")
        << "basicConstraints=CA:FALSE\nextendedKeyUsage=clientAuth\n";
    auto ca = [&](const std::string& name) {
      return Sh(absl::StrCat("openssl req -x509 -days 2", key, "-keyout ", d,
                             "/", name, ".key -out ", d, "/", name,
                             ".pem -subj /CN=", name, " -addext ",
                             "basicConstraints=critical,CA:TRUE -addext ",
                             "keyUsage=critical,keyCertSign,cRLSign"));
    };
    auto leaf = [&](const std::string& name, const std::string& cn,
                    const std::string& ext, const std::string& issuer) {
      return Sh(absl::StrCat("openssl req", key, "-keyout ", d, "/", name,
                             ".key -out ", d, "/", name,
                             ".csr -subj /CN=", cn)) &&
             Sh(absl::StrCat("openssl x509 -req -days 2 -in ", d, "/", name,
                             ".csr -CA ", d, "/", issuer, ".pem -CAkey ", d,
                             "/", issuer, ".key -CAcreateserial -out ", d, "/",
                             name, ".pem -extfile ", d, "/", ext, ".ext"));
    };
    ok_ = ca("ca") && ca("other-ca") &&
          leaf("server", "localhost", "server", "ca") &&
          leaf("client", "auv-7", "client", "ca") &&
          leaf("stranger", "auv-x", "client", "other-ca");
  }
  std::string dir_;
  bool ok_ = false;
};

// TLS channel credentials trusting `ca`, with a client certificate when
// `client` is not empty ("client" or "stranger").
std::shared_ptr<grpc::ChannelCredentials> Tls(const std::string& ca,
                                              const std::string& client = "") {
  const Pki& pki = Pki::Get();
  grpc::SslCredentialsOptions o;
  o.pem_root_certs = pki.Pem(ca + ".pem");
  if (!client.empty()) {
    o.pem_private_key = pki.Pem(client + ".key");
    o.pem_cert_chain = pki.Pem(client + ".pem");
  }
  return grpc::SslCredentials(o);
}

std::vector<std::string> ServerTlsFlags() {
  const Pki& pki = Pki::Get();
  return {"--tls-cert", pki.Path("server.pem"), "--tls-key",
          pki.Path("server.key")};
}

// ListMaps over `channel` with a short deadline: a refused connection must
// come back as an error, not wait for the test's timeout.
grpc::Status ListMaps(const std::shared_ptr<grpc::Channel>& channel,
                      const std::string& token = "") {
  auto maps = v1::MapService::NewStub(channel);
  auto ctx = Ctx(token);
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::seconds(10));
  v1::ListMapsResponse list;
  return maps->ListMaps(ctx.get(), {}, &list);
}

class TlsTest : public ::testing::Test {
 protected:
  static void TearDownTestSuite() { Pki::Remove(); }
  void SetUp() override {
    ASSERT_TRUE(Pki::Get().ok()) << "openssl could not make the test PKI";
  }
  void TearDown() override {
    if (server_) {
      EXPECT_EQ(server_->Stop(), 0) << server_->Log();
    }
  }
  void StartServer(std::vector<std::string> args,
                   std::shared_ptr<grpc::ChannelCredentials> creds) {
    ServerProcess::Options o;
    o.args = std::move(args);
    o.credentials = std::move(creds);
    auto s = ServerProcess::Start(o);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
  }
  std::unique_ptr<ServerProcess> server_;
};

TEST_F(TlsTest, TlsClientTrustingTheCaWorksOthersAreRefused) {
  StartServer(ServerTlsFlags(), Tls("ca"));
  EXPECT_NE(server_->Log().find(", TLS"), std::string::npos);
  auto maps = v1::MapService::NewStub(server_->channel());
  v1::CreateMapResponse created;
  grpc::Status s =
      maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created);
  ASSERT_TRUE(s.ok()) << s.error_message();
  v1::ListMapsResponse list;
  ASSERT_TRUE(maps->ListMaps(Ctx().get(), {}, &list).ok());
  ASSERT_EQ(list.map_ids_size(), 1);
  EXPECT_EQ(list.map_ids(0), "reef");

  // Plaintext to the TLS port, and TLS trusting another CA.
  EXPECT_EQ(ListMaps(server_->NewChannel(grpc::InsecureChannelCredentials()))
                .error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(ListMaps(server_->NewChannel(Tls("other-ca"))).error_code(),
            grpc::StatusCode::UNAVAILABLE);
  // A client certificate is accepted but not needed without a client CA.
  EXPECT_TRUE(ListMaps(server_->NewChannel(Tls("ca", "stranger"))).ok());
}

TEST_F(TlsTest, MutualTlsNeedsAClientCertificateFromTheClientCa) {
  std::vector<std::string> args = ServerTlsFlags();
  args.insert(args.end(), {"--tls-client-ca", Pki::Get().Path("ca.pem")});
  StartServer(args, Tls("ca", "client"));
  EXPECT_TRUE(ListMaps(server_->channel()).ok());
  EXPECT_TRUE(ListMaps(server_->NewChannel(Tls("ca", "client"))).ok());
  // No client certificate, one from another CA, no TLS at all.
  EXPECT_EQ(ListMaps(server_->NewChannel(Tls("ca"))).error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(ListMaps(server_->NewChannel(Tls("ca", "stranger"))).error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(ListMaps(server_->NewChannel(grpc::InsecureChannelCredentials()))
                .error_code(),
            grpc::StatusCode::UNAVAILABLE);
  // The refused handshakes did not take the server down.
  EXPECT_TRUE(server_->Running());
  EXPECT_TRUE(ListMaps(server_->channel()).ok());
}

TEST_F(TlsTest, TokensAreStillEnforcedOverTls) {
  char tmpl[] = "/tmp/topomap-tls-tokens-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string tokens = std::string(tmpl) + "/tokens";
  std::ofstream(tokens) << "r3ad read\nwr1te write\n";
  std::vector<std::string> args = ServerTlsFlags();
  args.insert(args.end(), {"--tokens", tokens});
  StartServer(args, Tls("ca"));
  auto maps = v1::MapService::NewStub(server_->channel());
  v1::CreateMapResponse created;
  EXPECT_EQ(maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created)
                .error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(
      maps->CreateMap(Ctx("forged").get(), TestScene::NewMap("reef"), &created)
          .error_code(),
      grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(
      maps->CreateMap(Ctx("r3ad").get(), TestScene::NewMap("reef"), &created)
          .error_code(),
      grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(ListMaps(server_->channel()).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  ASSERT_TRUE(
      maps->CreateMap(Ctx("wr1te").get(), TestScene::NewMap("reef"), &created)
          .ok());
  v1::ListMapsResponse list;
  ASSERT_TRUE(maps->ListMaps(Ctx("r3ad").get(), {}, &list).ok());
  EXPECT_EQ(list.map_ids_size(), 1);
  std::filesystem::remove_all(tmpl);
}

// Bad TLS flags: exit code 2 at start-up and a message naming the flag.
TEST_F(TlsTest, BadTlsFlagsStopTheStartWithExitCodeTwo) {
  const Pki& pki = Pki::Get();
  char tmpl[] = "/tmp/topomap-tls-bad-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const std::vector<std::string> base = {"--listen", "127.0.0.1:0", "--db",
                                         dir + "/topomap.db"};
  struct Case {
    std::vector<std::string> flags;
    std::string expected;  // in the output
  } cases[] = {
      {{"--tls-cert", pki.Path("server.pem"), "--tls-key", dir + "/nope.key"},
       "--tls-key: " + dir + "/nope.key does not exist"},
      {{"--tls-cert", pki.Path("server.pem")},
       "--tls-cert: needs both --tls-cert and --tls-key"},
      {{"--tls-key", pki.Path("server.key")},
       "--tls-key: needs both --tls-cert and --tls-key"},
      // Unreadable: a folder (chmod does not stop root, which runs CI).
      {{"--tls-cert", dir, "--tls-key", pki.Path("server.key")},
       "--tls-cert: " + dir + " is not a regular file"},
      // Swapped files.
      {{"--tls-cert", pki.Path("server.key"), "--tls-key",
        pki.Path("server.pem")},
       "--tls-cert: " + pki.Path("server.key") + " is not a PEM file"},
      {{"--tls-cert", pki.Path("server.pem"), "--tls-key",
        pki.Path("server.pem")},
       "--tls-key: " + pki.Path("server.pem") + " is not a PEM file"},
      // A key of another certificate.
      {{"--tls-cert", pki.Path("server.pem"), "--tls-key",
        pki.Path("client.key")},
       "--tls-key: " + pki.Path("client.key") +
           " is not the key of the certificate in " + pki.Path("server.pem")},
      {{"--tls-client-ca", pki.Path("ca.pem")},
       "--tls-client-ca: needs --tls-cert and --tls-key"},
      {{"--tls-cert", pki.Path("server.pem"), "--tls-key",
        pki.Path("server.key"), "--tls-client-ca", dir + "/none.pem"},
       "--tls-client-ca: " + dir + "/none.pem does not exist"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = base;
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    const ExitResult r = RunTopomapd(args);
    EXPECT_EQ(r.code, 2) << c.expected << "\n" << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos)
        << "wanted: " << c.expected << "\ngot: " << r.output;
  }
  // Nothing was started: no database was created.
  EXPECT_FALSE(std::filesystem::exists(dir + "/topomap.db"));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace topomap::tests
