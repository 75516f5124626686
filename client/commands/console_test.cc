#include "client/commands/console.h"

#include <gtest/gtest.h>

namespace topomap::client {
namespace {

TEST(ParseEndpointTest, EachForm) {
  auto p = ParseEndpoint("place:7", "cam");
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->place_id(), 7);
  auto xy = ParseEndpoint("1.5,-2", "cam");
  ASSERT_TRUE(xy.ok());
  EXPECT_DOUBLE_EQ(xy->position().x(), 1.5);
  EXPECT_DOUBLE_EQ(xy->position().y(), -2);
  auto v = ParseEndpoint("vehicle:auv1", "cam");
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(v->vehicle_id(), "auv1");
}

TEST(ParseEndpointTest, Errors) {
  EXPECT_EQ(ParseEndpoint("place:x", "cam").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseEndpoint("place:0", "cam").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseEndpoint("nowhere", "cam").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseEndpoint("image:/nonexistent.jpg", "cam").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace topomap::client
