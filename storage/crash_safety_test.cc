// SIGKILLs a child that commits frames at random moments and checks that
// every acknowledged frame survived, exactly once, in an intact database.
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <random>
#include <set>
#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/gcs/gcs_test_util.h"
#include "storage/sqlite_db.h"
#include "storage/sqlite_store.h"
#include "storage/test_dir.h"
#include "storage/test_frames.h"
#include "storage/test_store_backend.h"

namespace topomap::storage {
namespace {

using testing::Backend;
using testing::TestStoreLocation;

struct Child {
  pid_t pid = -1;
  int out = -1;  // read end of its stdout
};

Child Spawn(const std::string& db, int64_t first) {
  int fds[2];
  EXPECT_EQ(pipe(fds), 0);
  Child c;
  c.pid = fork();
  if (c.pid == 0) {
    dup2(fds[1], STDOUT_FILENO);
    close(fds[0]);
    close(fds[1]);
    const std::string seq = std::to_string(first);
    execl(STORAGE_CRASH_CHILD, STORAGE_CRASH_CHILD, db.c_str(), seq.c_str(),
          static_cast<char*>(nullptr));
    _exit(127);
  }
  close(fds[1]);
  c.out = fds[0];
  return c;
}

// Parses complete "ACK <seq>" lines; a torn last line is not an ack.
void ParseAcks(const std::string& text, std::set<int64_t>& acked) {
  size_t start = 0;
  while (true) {
    const size_t end = text.find('\n', start);
    if (end == std::string::npos) break;
    long long seq = 0;
    if (std::sscanf(text.c_str() + start, "ACK %lld", &seq) == 1) {
      acked.insert(seq);
    }
    start = end + 1;
  }
}

// Reads the child's output into `text` until it holds a complete ACK line;
// false if none came within `limit_ms` (a child that cannot commit at all).
bool ReadUntilFirstAck(int fd, std::string& text, int limit_ms) {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(limit_ms);
  char buf[4096];
  while (true) {
    std::set<int64_t> acks;
    ParseAcks(text, acks);
    if (!acks.empty()) return true;
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return false;
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(left.count())) <= 0) return false;
    const ssize_t n = read(fd, buf, sizeof(buf));
    if (n <= 0) return false;
    text.append(buf, n);
  }
}

class CrashSafetyTest : public ::testing::TestWithParam<Backend> {};

INSTANTIATE_TEST_SUITE_P(Stores, CrashSafetyTest,
                         ::testing::Values(Backend::kSqlite,
                                           Backend::kPostgres),
                         testing::BackendName);

// On PostgreSQL the child is the client: its kill drops the connection
// inside a transaction, which the server rolls back.
TEST_P(CrashSafetyTest, AcknowledgedFramesSurviveSigkill) {
  const TestStoreLocation location(GetParam());
  const std::string& path = location.spec();
  const bool sqlite = GetParam() == Backend::kSqlite;
  std::mt19937 rng(20240611);
  // The child needs ~0.2 s to start (dynamic loading of OpenCV and friends,
  // much longer on a loaded machine) and then commits a frame every few ms.
  // Even rounds kill it at a random moment after the spawn, so kills land
  // in start-up and schema creation; odd rounds only after its first
  // acknowledgement, so kills land in commits and checkpoints however slow
  // the machine is.
  std::uniform_int_distribution<int> delay_ms(50, 450);
  std::set<int64_t> acked;
  int64_t next = 0;
  constexpr int kKills = 24;
  int checked_deltas = 0;  // rounds that found a checkpoint a delta wrote
  int64_t checked_checkpoints = 0;
  for (int round = 0; round < kKills; ++round) {
    Child c = Spawn(path, next);
    ASSERT_GT(c.pid, 0);
    std::string text;
    if (round % 2 == 1) {
      ASSERT_TRUE(ReadUntilFirstAck(c.out, text, 60'000))
          << "the child acknowledged nothing within 60 s";
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(rng)));
    ASSERT_EQ(kill(c.pid, SIGKILL), 0);
    int wstatus = 0;
    ASSERT_EQ(waitpid(c.pid, &wstatus, 0), c.pid);
    // It died of the kill, not of an error of its own.
    ASSERT_TRUE(WIFSIGNALED(wstatus))
        << "child exited " << WEXITSTATUS(wstatus);
    char buf[4096];
    ssize_t n;
    while ((n = read(c.out, buf, sizeof(buf))) > 0) text.append(buf, n);
    close(c.out);
    ParseAcks(text, acked);
    if (!acked.empty()) next = *acked.rbegin() + 1;

    if (sqlite) {
      absl::StatusOr<Database> db = Database::Open(path, {.create = false});
      if (!db.ok() && acked.empty()) continue;  // killed before creating it
      ASSERT_TRUE(db.ok()) << db.status();
      absl::StatusOr<std::vector<std::string>> integrity =
          db->QueryTexts("PRAGMA integrity_check");
      if (acked.empty() && !integrity.ok()) continue;  // not even a header
      ASSERT_TRUE(integrity.ok()) << integrity.status();
      EXPECT_EQ(*integrity, std::vector<std::string>{"ok"})
          << "round " << round;
      absl::StatusOr<std::vector<std::string>> fk =
          db->QueryTexts("PRAGMA foreign_key_check");
      ASSERT_TRUE(fk.ok());
      EXPECT_TRUE(fk->empty()) << "round " << round;
    }  // PostgreSQL checks its foreign keys at every statement.
    if (acked.empty()) continue;
    // Every acknowledged frame is there; none twice.
    absl::StatusOr<int64_t> twice = location.QueryInt(
        "SELECT count(*) FROM (SELECT sequence FROM frames WHERE map = 'm' "
        "AND vehicle = 'auv' GROUP BY sequence HAVING count(*) > 1) d");
    ASSERT_TRUE(twice.ok()) << twice.status();
    EXPECT_EQ(*twice, 0) << "round " << round;
    absl::StatusOr<int64_t> found = location.QueryInt(absl::StrCat(
        "SELECT count(DISTINCT sequence) FROM frames WHERE map = 'm' AND "
        "vehicle = 'auv' AND sequence IN (",
        absl::StrJoin(acked, ","), ")"));
    ASSERT_TRUE(found.ok()) << found.status();
    ASSERT_EQ(*found, static_cast<int64_t>(acked.size()))
        << "acknowledged frames lost in round " << round;
    // The checkpoint is whole: the one its number names, cell for cell,
    // whether a full one or a delta over the one before wrote it last.
    std::unique_ptr<engine::MapStore> store = location.Open();
    ASSERT_NE(store, nullptr);
    auto map = store->LoadMap(MapId("m"));
    ASSERT_TRUE(map.ok()) << map.status();
    if (map->checkpoint) {
      const int64_t k = map->checkpoint->frames;
      ASSERT_GE(k, 1);
      ASSERT_EQ(map->checkpoint->sensors.size(), 1u);
      gcs::testing_util::ExpectStatesIdentical(
          testing::CrashCheckpoint(MapId("m"), k).sensors[0].gcs,
          map->checkpoint->sensors[0].gcs);
      if (k > 1 && k % 4 != 0) ++checked_deltas;
      checked_checkpoints = std::max<int64_t>(checked_checkpoints, k);
    }
  }
  // At least one acknowledgement per odd round.
  EXPECT_GE(acked.size(), static_cast<size_t>(kKills / 2))
      << "the child barely ran; the test proved little";
  EXPECT_GT(checked_deltas, 0)
      << "no kill left a checkpoint written by a delta (the newest was "
      << checked_checkpoints << ")";
}

}  // namespace
}  // namespace topomap::storage
