// --config FILE (CLI11's TOML/INI reader): the file's settings are used,
// a flag on the command line wins over the file, and a bad value or an
// unknown key in the file stops the start with exit code 2 naming it.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

class ConfigTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/topomap-config-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    port_ = FreePort();
    ASSERT_GT(port_, 0);
    config_ = dir_ + "/topomapd.toml";
    std::ofstream(config_) << "# topomapd test configuration\n"
                           << "listen = \"127.0.0.1:" << port_ << "\"\n"
                           << "db = \"" << dir_ << "/from-config.db\"\n"
                           << "log-level = \"warn\"\n"
                           << "max-message-bytes = 1048576\n"
                           << "max-inflight-ingests = 4\n"
                           << "drain-seconds = 1\n";
  }
  void TearDown() override {
    if (server_) {
      EXPECT_EQ(server_->Stop(), 0) << server_->Log();
    }
    server_.reset();
    std::filesystem::remove_all(dir_);
  }
  void StartServer(const std::vector<std::string>& extra) {
    ServerProcess::Options o;
    o.dir = dir_;
    o.default_args = false;
    o.args = {"--config", config_};
    o.args.insert(o.args.end(), extra.begin(), extra.end());
    o.port = port_;  // where the file says it listens
    auto s = ServerProcess::Start(o);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
  }
  // A 2 MiB frame: over the file's 1 MiB message limit.
  grpc::Status IngestTwoMiB() {
    v1::IngestFrameRequest r;
    r.set_map_id("reef");
    r.mutable_frame()->set_vehicle_id("auv");
    auto* o = r.mutable_frame()->add_observations();
    o->set_sensor_id("cam");
    o->set_image(std::string(2 << 20, 'x'));
    auto mapping = v1::MappingService::NewStub(server_->channel());
    v1::IngestFrameResponse resp;
    return mapping->IngestFrame(Ctx().get(), r, &resp);
  }
  ExitResult RunWith(const std::string& line) {
    const std::string bad = dir_ + "/bad.toml";
    std::ofstream(bad) << "listen = \"127.0.0.1:0\"\n"
                       << "db = \"" << dir_ << "/bad.db\"\n"
                       << line << "\n";
    return RunTopomapd({"--config", bad});
  }

  std::string dir_, config_;
  int port_ = 0;
  std::unique_ptr<ServerProcess> server_;
};

TEST_F(ConfigTest, TheFileIsHonoured) {
  StartServer({});
  // Start() reached health on the file's port; the database is the file's.
  auto maps = v1::MapService::NewStub(server_->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/from-config.db"));
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/topomap.db"));
  // Its message limit.
  EXPECT_EQ(IngestTwoMiB().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  // Its log level: warn hides the info lines ("listening on ...").
  EXPECT_EQ(server_->Log().find("listening on"), std::string::npos)
      << server_->Log();
}

TEST_F(ConfigTest, AFlagOverridesTheFile) {
  StartServer({"--log-level", "info", "--max-message-bytes", "4194304"});
  const std::string log = server_->Log();
  EXPECT_NE(log.find(absl::StrCat("listening on 127.0.0.1:", port_)),
            std::string::npos)
      << log;
  auto maps = v1::MapService::NewStub(server_->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
  // 2 MiB now passes the transport and fails as the garbage image it is.
  EXPECT_EQ(IngestTwoMiB().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(ConfigTest, BadValuesInTheFileExitWithTwoNamingTheOption) {
  struct Case {
    std::string line, expected;
  } cases[] = {
      {"max-inflight-ingests = 0", "--max-inflight-ingests"},
      {"threads = \"many\"", "--threads"},
      {"drain-seconds = -5", "--drain-seconds"},
      {"log-level = \"loud\"", "--log-level"},
      {"watch-queue = 2", "--watch-queue"},
      // A misspelt key is an error, not silently ignored.
      {"max-inflight-ingest = 3", "max-inflight-ingest"},
  };
  for (const Case& c : cases) {
    const ExitResult r = RunWith(c.line);
    EXPECT_EQ(r.code, 2) << c.line << "\n" << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.line << "\n"
                                                            << r.output;
  }
  const ExitResult missing = RunTopomapd({"--config", dir_ + "/none.toml"});
  EXPECT_EQ(missing.code, 2) << missing.output;
  EXPECT_NE(missing.output.find("none.toml"), std::string::npos)
      << missing.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/bad.db"));
}

}  // namespace
}  // namespace topomap::tests
