#include "server/stream_limiter.h"

#include <gtest/gtest.h>

namespace topomap::server {
namespace {

TEST(StreamLimiterTest, PeerHostDropsThePort) {
  EXPECT_EQ(StreamLimiter::PeerHost("ipv4:10.0.0.7:51234"), "ipv4:10.0.0.7");
  EXPECT_EQ(StreamLimiter::PeerHost("ipv6:[::1]:5"), "ipv6:[::1]");
  EXPECT_EQ(StreamLimiter::PeerHost("unix:/tmp/s"), "unix:/tmp/s");
}

TEST(StreamLimiterTest, CapsOverallPerPeerAndPerToken) {
  StreamLimiter limiter({.max_streams = 4,
                         .max_streams_per_peer = 2,
                         .max_streams_per_token = 3});
  auto a1 = limiter.Acquire("ipv4:1.1.1.1:1", "t");
  auto a2 = limiter.Acquire("ipv4:1.1.1.1:2", "t");
  ASSERT_TRUE(a1.ok() && a2.ok());
  auto a3 = limiter.Acquire("ipv4:1.1.1.1:3", "u");  // same address
  EXPECT_TRUE(absl::IsResourceExhausted(a3.status()));
  auto b1 = limiter.Acquire("ipv4:2.2.2.2:1", "t");
  ASSERT_TRUE(b1.ok());
  auto b2 = limiter.Acquire("ipv4:2.2.2.2:2", "t");  // token's 4th
  EXPECT_TRUE(absl::IsResourceExhausted(b2.status()));
  EXPECT_NE(b2.status().message().find("per token"), absl::string_view::npos);
  auto c1 = limiter.Acquire("ipv4:3.3.3.3:1", "");
  ASSERT_TRUE(c1.ok());
  auto d1 = limiter.Acquire("ipv4:4.4.4.4:1", "");  // 5th overall
  EXPECT_TRUE(absl::IsResourceExhausted(d1.status()));
  EXPECT_EQ(limiter.open(), 4);
  a1->reset();
  EXPECT_TRUE(limiter.Acquire("ipv4:1.1.1.1:9", "").ok());  // released
  EXPECT_EQ(limiter.open(), 3);  // the temporary slot went again
}

}  // namespace
}  // namespace topomap::server
