#include "server/health_service.h"

#include <gtest/gtest.h>

namespace topomap::server {
namespace {

using grpc::health::v1::HealthCheckResponse;

grpc::Status Check(HealthService& h, const std::string& service,
                   HealthCheckResponse* out) {
  grpc::ServerContext context;
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  return h.Check(&context, &req, out);
}

TEST(HealthServiceTest, WholeServerIsServingFromTheStart) {
  HealthService h;
  HealthCheckResponse r;
  ASSERT_TRUE(Check(h, "", &r).ok());
  EXPECT_EQ(r.status(), HealthCheckResponse::SERVING);
}

TEST(HealthServiceTest, UnknownServiceIsNotFoundUntilRegistered) {
  HealthService h;
  HealthCheckResponse r;
  EXPECT_EQ(Check(h, "topomap.v1.MapService", &r).error_code(),
            grpc::StatusCode::NOT_FOUND);
  h.SetServingStatus("topomap.v1.MapService", false);
  ASSERT_TRUE(Check(h, "topomap.v1.MapService", &r).ok());
  EXPECT_EQ(r.status(), HealthCheckResponse::NOT_SERVING);
}

TEST(HealthServiceTest, OverallStatusSetsEveryName) {
  HealthService h;
  h.SetServingStatus("a", true);
  h.SetServingStatus(false);
  HealthCheckResponse r;
  ASSERT_TRUE(Check(h, "", &r).ok());
  EXPECT_EQ(r.status(), HealthCheckResponse::NOT_SERVING);
  ASSERT_TRUE(Check(h, "a", &r).ok());
  EXPECT_EQ(r.status(), HealthCheckResponse::NOT_SERVING);
  h.SetServingStatus(true);
  ASSERT_TRUE(Check(h, "a", &r).ok());
  EXPECT_EQ(r.status(), HealthCheckResponse::SERVING);
}

TEST(HealthServiceTest, ShutdownIsNotServingForGood) {
  HealthService h;
  h.SetServingStatus("a", true);
  h.Shutdown();
  h.SetServingStatus(true);
  h.SetServingStatus("a", true);
  HealthCheckResponse r;
  ASSERT_TRUE(Check(h, "", &r).ok());
  EXPECT_EQ(r.status(), HealthCheckResponse::NOT_SERVING);
  ASSERT_TRUE(Check(h, "a", &r).ok());
  EXPECT_EQ(r.status(), HealthCheckResponse::NOT_SERVING);
}

}  // namespace
}  // namespace topomap::server
