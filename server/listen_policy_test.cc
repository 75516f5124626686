#include "server/listen_policy.h"

#include <gtest/gtest.h>

namespace topomap::server {
namespace {

TEST(ListenPolicyTest, LoopbackAddresses) {
  EXPECT_TRUE(IsLoopbackListen("127.0.0.1:50051"));
  EXPECT_TRUE(IsLoopbackListen("127.3.4.5:0"));
  EXPECT_TRUE(IsLoopbackListen("localhost:50051"));
  EXPECT_TRUE(IsLoopbackListen("LocalHost:1"));
  EXPECT_TRUE(IsLoopbackListen("[::1]:50051"));
  EXPECT_TRUE(IsLoopbackListen("unix:/tmp/topomap.sock"));
}

TEST(ListenPolicyTest, NetworkAddresses) {
  EXPECT_FALSE(IsLoopbackListen("0.0.0.0:50051"));
  EXPECT_FALSE(IsLoopbackListen("[::]:50051"));
  EXPECT_FALSE(IsLoopbackListen("10.0.0.5:50051"));
  EXPECT_FALSE(IsLoopbackListen("server:50051"));
  EXPECT_FALSE(IsLoopbackListen("127.example.org:50051"));
  EXPECT_FALSE(IsLoopbackListen("127.0.0.1.nip.io:50051"));
}

TEST(ListenPolicyTest, NetworkNeedsTokensOrAllowInsecure) {
  const absl::Status refused = CheckListenPolicy("0.0.0.0:50051", false, false);
  EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("--allow-insecure"), std::string::npos);
  EXPECT_NE(refused.message().find("0.0.0.0:50051"), std::string::npos);
  EXPECT_TRUE(CheckListenPolicy("0.0.0.0:50051", true, false).ok());
  EXPECT_TRUE(CheckListenPolicy("0.0.0.0:50051", false, true).ok());
  EXPECT_TRUE(CheckListenPolicy("127.0.0.1:50051", false, false).ok());
}

TEST(ListenPolicyTest, TheMessageNamesTheFlag) {
  EXPECT_EQ(CheckListenPolicy("0.0.0.0:1", false, false)
                .message()
                .rfind("--listen 0.0.0.0:1", 0),
            0u);
  EXPECT_EQ(CheckListenPolicy("0.0.0.0:1", false, false, "--http-listen")
                .message()
                .rfind("--http-listen 0.0.0.0:1", 0),
            0u);
}

}  // namespace
}  // namespace topomap::server
