// Tokens: every write rpc without a token, with a bad one and with a
// read-only one; reads with a read-only token.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

class AuthTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/topomap-auth-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    std::ofstream(dir_ + "/tokens")
        << "# test tokens\nr3ad read\nwr1te write\n";
    auto s = ServerProcess::Start(dir_, {"--tokens", dir_ + "/tokens"});
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    maps_ = v1::MapService::NewStub(server_->channel());
    mapping_ = v1::MappingService::NewStub(server_->channel());
    nav_ = v1::NavigationService::NewStub(server_->channel());
    backup_ = v1::BackupService::NewStub(server_->channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps_
            ->CreateMap(Ctx("wr1te").get(), TestScene::NewMap("reef"), &created)
            .ok());
  }
  void TearDown() override {
    if (server_) {
      EXPECT_EQ(server_->Stop(), 0);
    }
    server_.reset();
    std::filesystem::remove_all(dir_);
  }

  // Runs every write rpc with `token`; returns their codes.
  std::vector<grpc::StatusCode> Writes(const std::string& token) {
    std::vector<grpc::StatusCode> codes;
    v1::CreateMapResponse c;
    codes.push_back(
        maps_->CreateMap(Ctx(token).get(), TestScene::NewMap("new"), &c)
            .error_code());
    v1::DeleteMapRequest d;
    d.set_map_id("reef");
    v1::DeleteMapResponse dr;
    codes.push_back(maps_->DeleteMap(Ctx(token).get(), d, &dr).error_code());
    v1::AddSensorRequest a;
    a.set_map_id("reef");
    a.mutable_sensor()->set_sensor_id("laser");
    a.mutable_sensor()->set_kind(v1::SENSOR_KIND_DESCRIPTORS);
    a.mutable_sensor()->set_descriptor_dimension(4);
    v1::AddSensorResponse ar;
    codes.push_back(maps_->AddSensor(Ctx(token).get(), a, &ar).error_code());
    std::mt19937 rng(1);
    v1::IngestFrameResponse ir;
    codes.push_back(
        mapping_
            ->IngestFrame(
                Ctx(token).get(),
                TestScene::SonarFrame("reef", "auv", 0, Pose2d{1, 1, 0}, rng),
                &ir)
            .error_code());
    auto ctx = Ctx(token);
    auto stream = mapping_->IngestStream(ctx.get());
    stream->Write(
        TestScene::SonarFrame("reef", "auv", 0, Pose2d{1, 1, 0}, rng));
    stream->WritesDone();
    v1::IngestAck ack;
    while (stream->Read(&ack)) {
    }
    codes.push_back(stream->Finish().error_code());
    v1::BackupMapRequest b;
    b.set_map_id("reef");
    b.set_name("b.db");
    v1::BackupMapResponse br;
    codes.push_back(backup_->BackupMap(Ctx(token).get(), b, &br).error_code());
    return codes;
  }
  v1::MapDescription Describe() {
    v1::DescribeMapRequest d;
    d.set_map_id("reef");
    v1::MapDescription desc;
    EXPECT_TRUE(maps_->DescribeMap(Ctx("r3ad").get(), d, &desc).ok());
    return desc;
  }

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<v1::MapService::Stub> maps_;
  std::unique_ptr<v1::MappingService::Stub> mapping_;
  std::unique_ptr<v1::NavigationService::Stub> nav_;
  std::unique_ptr<v1::BackupService::Stub> backup_;
};

TEST_F(AuthTest, WritesNeedAWriteToken) {
  for (auto code : Writes(""))
    EXPECT_EQ(code, grpc::StatusCode::UNAUTHENTICATED);
  for (auto code : Writes("forged")) {
    EXPECT_EQ(code, grpc::StatusCode::UNAUTHENTICATED);
  }
  for (auto code : Writes("r3ad")) {
    EXPECT_EQ(code, grpc::StatusCode::PERMISSION_DENIED);
  }
  // None of them changed anything.
  const v1::MapDescription desc = Describe();
  EXPECT_EQ(desc.frames(), 0);
  EXPECT_EQ(desc.sensors_size(), 2);
  v1::ListMapsResponse list;
  ASSERT_TRUE(maps_->ListMaps(Ctx("r3ad").get(), {}, &list).ok());
  EXPECT_EQ(list.map_ids_size(), 1);
}

TEST_F(AuthTest, ReadsNeedAToken) {
  v1::ListMapsResponse list;
  EXPECT_EQ(maps_->ListMaps(Ctx().get(), {}, &list).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(maps_->ListMaps(Ctx("forged").get(), {}, &list).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(maps_->ListMaps(Ctx("r3ad").get(), {}, &list).ok());
  EXPECT_TRUE(maps_->ListMaps(Ctx("wr1te").get(), {}, &list).ok());
  // A write token writes.
  std::mt19937 rng(1);
  v1::IngestFrameResponse r;
  EXPECT_TRUE(
      mapping_
          ->IngestFrame(
              Ctx("wr1te").get(),
              TestScene::SonarFrame("reef", "auv", 0, Pose2d{1, 1, 0}, rng), &r)
          .ok());
  EXPECT_EQ(Describe().frames(), 1);
}

}  // namespace
}  // namespace topomap::tests
