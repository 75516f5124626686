#include "server/server_options.h"

#include <gtest/gtest.h>

#include <vector>

namespace topomap::server {
namespace {

int Parse(std::vector<std::string> args, ServerOptions* o) {
  std::vector<char*> argv;
  std::string name = "topomapd";
  argv.push_back(name.data());
  for (auto& a : args) argv.push_back(a.data());
  return ParseServerOptions(static_cast<int>(argv.size()), argv.data(), o);
}

TEST(ServerOptionsTest, DefaultsAreValid) {
  ServerOptions o;
  EXPECT_TRUE(o.Validate().ok()) << o.Validate();
  EXPECT_EQ(o.listen, "127.0.0.1:50051");
  EXPECT_EQ(o.max_message_bytes, 16 << 20);
}

TEST(ServerOptionsTest, ParsesFlags) {
  ServerOptions o;
  EXPECT_EQ(Parse({"--listen", "127.0.0.1:6000", "--threads", "8",
                   "--reflection", "--db", "/tmp/x.db"},
                  &o),
            -1);
  EXPECT_EQ(o.listen, "127.0.0.1:6000");
  EXPECT_EQ(o.threads, 8);
  EXPECT_TRUE(o.reflection);
  EXPECT_EQ(o.db, "/tmp/x.db");
}

TEST(ServerOptionsTest, BadValuesExitWithTwo) {
  ServerOptions o;
  EXPECT_EQ(Parse({"--listen", "nonsense"}, &o), 2);
  ServerOptions o2;
  EXPECT_EQ(Parse({"--threads", "0"}, &o2), 2);
  ServerOptions o3;
  EXPECT_EQ(Parse({"--no-such-flag"}, &o3), 2);
  ServerOptions o4;
  EXPECT_EQ(Parse({"--tls-cert", "/nonexistent.pem"}, &o4), 2);
  ServerOptions o5;
  EXPECT_EQ(Parse({"--db", "/nonexistent/dir/x.db"}, &o5), 2);
  ServerOptions o6;
  EXPECT_EQ(Parse({"--log-level", "loud"}, &o6), 2);
  ServerOptions o7;
  EXPECT_EQ(Parse({"--perception-memory-mb", "8"}, &o7), 2);
}

TEST(ServerOptionsTest, PerceptionMemoryBudget) {
  ServerOptions o;
  EXPECT_EQ(o.perception_memory_mb, 2048);
  EXPECT_EQ(Parse({"--perception-memory-mb", "512"}, &o), -1);
  EXPECT_EQ(o.perception_memory_mb, 512);
}

TEST(ServerOptionsTest, ReplicaIdNeedsAPostgresDb) {
  ServerOptions o;
  EXPECT_TRUE(o.replica_id.empty());
  EXPECT_EQ(o.lease_ttl_seconds, 10.0);
  EXPECT_EQ(Parse({"--replica-id", "r1", "--db", "/tmp/x.db"}, &o), 2);
  ServerOptions p;
  EXPECT_EQ(Parse({"--replica-id", "r1", "--db",
                   "postgresql://topomap@127.0.0.1/topomap",
                   "--lease-ttl-seconds", "2", "--lease-idle-seconds", "1"},
                  &p),
            -1);
  EXPECT_EQ(p.replica_id, "r1");
  EXPECT_EQ(p.lease_ttl_seconds, 2.0);
  EXPECT_EQ(p.lease_idle_seconds, 1.0);
  ServerOptions q;
  EXPECT_EQ(Parse({"--lease-ttl-seconds", "0"}, &q), 2);
}

TEST(ServerOptionsTest, HttpListenIsOffByDefaultAndChecked) {
  ServerOptions o;
  EXPECT_EQ(o.http_listen, "");
  EXPECT_EQ(Parse({"--http-listen", "127.0.0.1:8080"}, &o), -1);
  EXPECT_EQ(o.http_listen, "127.0.0.1:8080");
  ServerOptions bad;
  bad.http_listen = "8080";
  EXPECT_NE(bad.Validate().message().find("http-listen"), std::string::npos);
  // Reachable from the network: tokens or --allow-insecure, as --listen.
  ServerOptions open;
  open.http_listen = "0.0.0.0:8080";
  const absl::Status refused = open.Validate();
  EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("--http-listen 0.0.0.0:8080"),
            std::string::npos)
      << refused;
  open.allow_insecure = true;
  EXPECT_TRUE(open.Validate().ok()) << open.Validate();
}

}  // namespace
}  // namespace topomap::server
