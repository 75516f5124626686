#include "server/token_authorizer.h"

#include <gtest/gtest.h>

namespace topomap::server {
namespace {

TEST(TokenAuthorizerTest, DisabledAllowsEverything) {
  TokenAuthorizer a;
  EXPECT_FALSE(a.enabled());
  EXPECT_TRUE(a.Check(std::nullopt, Access::kWrite).ok());
}

TEST(TokenAuthorizerTest, ChecksTokensAndAccess) {
  auto a =
      TokenAuthorizer::FromText("# comment\nreader read\n\nwriter write\n");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(a->Check("Bearer reader", Access::kRead).ok());
  EXPECT_EQ(a->Check("Bearer reader", Access::kWrite).code(),
            absl::StatusCode::kPermissionDenied);
  EXPECT_TRUE(a->Check("Bearer writer", Access::kWrite).ok());
  EXPECT_TRUE(a->Check("Bearer writer", Access::kRead).ok());
  EXPECT_EQ(a->Check("Bearer nobody", Access::kRead).code(),
            absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(a->Check("writer", Access::kRead).code(),
            absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(a->Check(std::nullopt, Access::kRead).code(),
            absl::StatusCode::kUnauthenticated);
}

TEST(TokenAuthorizerTest, RejectsBadFiles) {
  EXPECT_FALSE(TokenAuthorizer::FromText("").ok());
  EXPECT_FALSE(TokenAuthorizer::FromText("tok admin\n").ok());
  EXPECT_FALSE(TokenAuthorizer::FromText("tok read extra\n").ok());
  EXPECT_FALSE(TokenAuthorizer::FromText("a read\na write\n").ok());
  EXPECT_EQ(TokenAuthorizer::FromFile("/nonexistent/tokens").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace topomap::server
