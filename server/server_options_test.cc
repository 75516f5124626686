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

}  // namespace
}  // namespace topomap::server
