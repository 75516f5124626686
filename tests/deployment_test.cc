// How topomapd starts in a deployment (issue 17 item 5): a listen address
// reachable from the network needs tokens or --allow-insecure, and
// --version names the build. The real binary, as an operator runs it.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "tests/server_process.h"

namespace topomap::tests {
namespace {

class DeploymentTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/topomap-deploy-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    port_ = FreePort();
    ASSERT_GT(port_, 0);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::vector<std::string> Args(const std::string& host) const {
    return {"--listen",
            absl::StrCat(host, ":", port_),
            "--db",
            dir_ + "/topomap.db",
            "--drain-seconds",
            "1"};
  }
  // Starts with `args` only and returns the exit code of a SIGTERM stop.
  void StartAndStop(std::vector<std::string> args) {
    ServerProcess::Options o;
    o.dir = dir_;
    o.default_args = false;
    o.args = std::move(args);
    o.port = port_;
    auto s = ServerProcess::Start(o);
    ASSERT_TRUE(s.ok()) << s.status();
    auto health = CheckHealth((*s)->channel());
    ASSERT_TRUE(health.ok()) << health.status();
    EXPECT_EQ(*health, 1);  // SERVING
    EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
  }
  std::string dir_;
  int port_ = 0;
};

TEST_F(DeploymentTest, RefusesAnyAddressWithoutTokens) {
  for (const std::string host : {"0.0.0.0", "[::]"}) {
    const ExitResult r = RunTopomapd(Args(host));
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find(absl::StrCat("--listen ", host, ":", port_)),
              std::string::npos)
        << r.output;
    EXPECT_NE(r.output.find("--allow-insecure"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("--tokens"), std::string::npos) << r.output;
  }
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/topomap.db"))
      << "a refused start must not create the database";
}

TEST_F(DeploymentTest, AnyAddressStartsWithAllowInsecure) {
  std::vector<std::string> args = Args("0.0.0.0");
  args.push_back("--allow-insecure");
  StartAndStop(args);
}

TEST_F(DeploymentTest, AnyAddressStartsWithTokens) {
  const std::string tokens = dir_ + "/tokens.txt";
  std::ofstream(tokens) << "0123456789abcdef0123456789abcdef write\n";
  std::vector<std::string> args = Args("0.0.0.0");
  args.insert(args.end(), {"--tokens", tokens});
  StartAndStop(args);
}

TEST_F(DeploymentTest, LoopbackNeedsNeither) {
  StartAndStop(Args("127.0.0.1"));
}

TEST_F(DeploymentTest, VersionFlag) {
  const ExitResult r = RunTopomapd({"--version"});
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output, absl::StrCat("topomapd ", TOPOMAP_VERSION, "\n"));
}

}  // namespace
}  // namespace topomap::tests
