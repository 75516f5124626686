// TopomapClient against a real topomapd (tests/server_process.h).
#include "client/topomap_client.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::client {
namespace {

using tests::ServerProcess;
using tests::TestScene;

class TopomapClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = ServerProcess::Start();
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    ClientOptions o;
    o.server = server_->address();
    auto c = TopomapClient::Create(o);
    ASSERT_TRUE(c.ok()) << c.status();
    client_ = *std::move(c);
  }

  // `n` camera frames along +x, 6 cm apart, from sequence `first`.
  void Ingest(const std::string& map, int first, int n) {
    const TestScene& scene = TestScene::Get();
    for (int i = first; i < first + n; ++i) {
      const std::vector<uint8_t> jpeg =
          scene.Jpeg(Pose2d{1.5 + 0.06 * i, 1.5, 0.0});
      auto r = client_->IngestImage(map, "auv1", i, "cam",
                                    std::string(jpeg.begin(), jpeg.end()));
      ASSERT_TRUE(r.ok()) << r.status();
      EXPECT_EQ(r->sequence(), i);
      EXPECT_FALSE(r->duplicate());
    }
  }

  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<TopomapClient> client_;
};

TEST_F(TopomapClientTest, MapsIngestGraphAndDuplicates) {
  auto created = client_->CreateMap(TestScene::NewMap("reef"));
  ASSERT_TRUE(created.ok()) << created.status();
  EXPECT_EQ(created->sensors_size(), 2);
  EXPECT_EQ(client_->CreateMap(TestScene::NewMap("reef")).status().code(),
            absl::StatusCode::kAlreadyExists);
  auto ids = client_->ListMaps();
  ASSERT_TRUE(ids.ok());
  EXPECT_EQ(*ids, std::vector<std::string>{"reef"});
  ASSERT_NO_FATAL_FAILURE(Ingest("reef", 0, 12));

  // Sending a sequence again is answered from the store, changing nothing.
  const std::vector<uint8_t> jpeg =
      TestScene::Get().Jpeg(Pose2d{1.5 + 0.06 * 3, 1.5, 0.0});
  auto dup = client_->IngestImage("reef", "auv1", 3, "cam",
                                  std::string(jpeg.begin(), jpeg.end()));
  ASSERT_TRUE(dup.ok()) << dup.status();
  EXPECT_TRUE(dup->duplicate());

  auto d = client_->DescribeMap("reef");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->frames(), 12);
  // Small pages force many of them; all are merged.
  auto g = client_->GetMapGraph("reef", true, /*page_size=*/7);
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(static_cast<int>(g->places.size()), d->places());
  EXPECT_EQ(static_cast<int>(g->edges.size()), d->place_edges());
  EXPECT_EQ(static_cast<int>(g->nodes.size()), d->nodes());
  ASSERT_EQ(g->vehicles.size(), 1u);
  EXPECT_EQ(g->vehicles[0].trajectory_size(), 12);

  ASSERT_TRUE(client_->DeleteMap("reef").ok());
  EXPECT_EQ(client_->DescribeMap("reef").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(TopomapClientTest, WatchUntilCancelledAndBackup) {
  ASSERT_TRUE(client_->CreateMap(TestScene::NewMap("reef")).ok());
  WatchCancellation cancel;
  std::vector<int64_t> seen;
  std::mutex mu;
  absl::Status watch_status = absl::UnknownError("not run");
  std::thread watcher([&] {
    watch_status = client_->Watch(
        "reef",
        [&](const v1::MapChange& c) {
          std::lock_guard<std::mutex> l(mu);
          seen.push_back(c.sequence());
          return true;
        },
        &cancel);
  });
  // Frames until the watcher saw at least three (it may subscribe late).
  int next = 0;
  for (; next < 40; ++next) {
    ASSERT_NO_FATAL_FAILURE(Ingest("reef", next, 1));
    std::lock_guard<std::mutex> l(mu);
    if (seen.size() >= 3) break;
  }
  cancel.Cancel();
  watcher.join();
  EXPECT_TRUE(watch_status.ok()) << watch_status;
  ASSERT_GE(seen.size(), 3u);
  for (size_t i = 1; i < seen.size(); ++i) EXPECT_EQ(seen[i], seen[i - 1] + 1);
  EXPECT_LE(seen.back(), next);

  const std::string out = server_->dir() + "/reef-backup.db";
  auto bytes = client_->DownloadBackup("reef", out);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  EXPECT_EQ(static_cast<int64_t>(std::filesystem::file_size(out)), *bytes);
  std::ifstream in(out, std::ios::binary);
  std::string magic(15, '\0');
  in.read(magic.data(), 15);
  EXPECT_EQ(magic, "SQLite format 3");
}

TEST_F(TopomapClientTest, HealthAndUnreachableServerAreValues) {
  auto h = client_->Health();
  ASSERT_TRUE(h.ok()) << h.status();
  EXPECT_EQ(*h, grpc::health::v1::HealthCheckResponse::SERVING);
  const std::string address = server_->address();
  ASSERT_EQ(server_->Stop(), 0);
  ClientOptions o;
  o.server = address;
  o.max_retries = 2;
  o.initial_backoff = std::chrono::milliseconds(10);
  auto c = TopomapClient::Create(o);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ((*c)->ListMaps().status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ((*c)->Health().status().code(), absl::StatusCode::kUnavailable);
}

TEST(ClientOptionsTest, Validate) {
  ClientOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.max_retries = -1;
  EXPECT_FALSE(o.Validate().ok());
  o = ClientOptions();
  o.deadline = std::chrono::milliseconds(0);
  EXPECT_FALSE(TopomapClient::Create(o).ok());
  o = ClientOptions();
  o.tls_ca_file = "/nonexistent/ca.pem";
  EXPECT_EQ(TopomapClient::Create(o).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(ClientOptionsTest, ClientCertificateNeedsItsKeyAndTls) {
  ClientOptions o;
  o.tls_cert_file = "client.pem";
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  o.tls_key_file = "client.key";
  // Both given, but on a plaintext channel.
  const absl::Status plaintext = o.Validate();
  EXPECT_EQ(plaintext.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(plaintext.message().find("tls_ca_file"), std::string::npos)
      << plaintext;
  o.tls_ca_file = "ca.pem";
  EXPECT_TRUE(o.Validate().ok());
  o.tls_cert_file.clear();
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ClientOptionsTest, TlsFilesMustBeReadablePem) {
  const std::string dir = ::testing::TempDir();
  const std::string pem = dir + "/client_options_test_ca.pem";
  const std::string junk = dir + "/client_options_test_junk.pem";
  // Only the framing is checked here; gRPC parses the certificate itself.
  std::ofstream(pem) << "-----BEGIN CERTIFICATE-----\nAA==\n"
                        "-----END CERTIFICATE-----\n";
  std::ofstream(junk) << "not a certificate\n";
  ClientOptions o;
  o.tls_ca_file = junk;
  auto c = TopomapClient::Create(o);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(c.status().message().find("tls_ca_file"), std::string::npos)
      << c.status();
  o.tls_ca_file = pem;
  o.tls_cert_file = dir + "/client_options_test_missing.pem";
  o.tls_key_file = pem;
  c = TopomapClient::Create(o);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(c.status().message().find("tls_cert_file"), std::string::npos)
      << c.status();
  o.tls_cert_file = pem;
  o.tls_key_file = junk;
  c = TopomapClient::Create(o);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(c.status().message().find("tls_key_file"), std::string::npos)
      << c.status();
}

}  // namespace
}  // namespace topomap::client
