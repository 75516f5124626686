// Loading a stored map whose rows were damaged: a template database (one
// map with a camera and a descriptor sensor, a checkpoint and a replay
// tail, made once per process) is copied, one cell of one row of any table
// is overwritten with the input's value, and MapEngine::Open loads it over
// SqliteStore (options text, sensor configs, the checkpoint's rows and
// blobs, the frame log's payloads, replay). It must return a status and
// list the map as unavailable or serve it, never crash. Input: byte 0
// picks the (table, column), byte 1 the row, byte 2 the value's type
// (blob, text, integer, real, NULL), the rest is the value.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/engine/map_engine.h"
#include "storage/sqlite_db.h"
#include "storage/sqlite_store.h"

namespace {

using namespace topomap;
namespace fs = std::filesystem;

const std::string& Dir() {
  static const std::string dir = [] {
    std::string d = (fs::temp_directory_path() /
                     ("stored_map_fuzzer." + std::to_string(getpid())))
                        .string();
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

void Check(const absl::Status& s, const char* what) {
  if (!s.ok()) {
    std::cerr << what << ": " << s << "\n";
    std::abort();
  }
}

engine::FrameInput SonarFrame(int seq, std::mt19937& rng) {
  engine::FrameInput f;
  f.map = MapId("m");
  f.vehicle = VehicleId("auv");
  f.sequence = seq;
  f.timestamp_us = seq * 100000;
  f.pose_prior = Pose2d{0.05 * seq, 0.0, 0.0};
  engine::SensorObservation obs;
  obs.sensor = SensorId("sonar");
  obs.descriptors = DescriptorMatrix(12, 8);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int i = 0; i < obs.descriptors.size(); ++i) {
    obs.descriptors.data()[i] = static_cast<float>(byte(rng));
  }
  f.observations.push_back(std::move(obs));
  return f;
}

// The template database and every (table, column) of its schema.
struct Template {
  std::string path;
  std::vector<std::pair<std::string, std::string>> cells;
};

const Template& GetTemplate() {
  static const Template* t = [] {
    auto* out = new Template;
    out->path = Dir() + "/template.db";
    {
      storage::StoreOptions o;
      o.path = out->path;
      o.synchronous = storage::Synchronous::kNormal;
      auto store = storage::SqliteStore::Open(o);
      Check(store.status(), "open template");
      engine::EngineOptions eo;
      eo.checkpoint_every_frames = 1000;
      engine::MapEngine engine(store->get(), eo);
      Check(engine.Open().status(), "engine open");
      Check(engine.CreateMap(
                MapId("m"), engine::MapOptions(),
                {engine::SensorConfig::Camera(
                     SensorId("cam"),
                     CameraModel::FromMetresPerPixel(64, 48, 0.01)),
                 engine::SensorConfig::Descriptors(SensorId("sonar"), 8, 1.0)}),
            "create map");
      std::mt19937 rng(1);
      for (int i = 0; i < 8; ++i) {
        Check(engine.Ingest(SonarFrame(i, rng)).status(), "ingest");
      }
      Check(engine.CheckpointAll(), "checkpoint");
      for (int i = 8; i < 12; ++i) {  // the replay tail
        Check(engine.Ingest(SonarFrame(i, rng)).status(), "ingest");
      }
    }
    auto db = storage::Database::Open(out->path, {});
    Check(db.status(), "reopen");
    Check(db->Exec("PRAGMA wal_checkpoint(TRUNCATE)"), "wal");
    auto tables = db->QueryTexts(
        "SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name");
    Check(tables.status(), "tables");
    for (const std::string& table : *tables) {
      auto cols = db->QueryTexts("SELECT name FROM pragma_table_info('" +
                                 table + "') ORDER BY cid");
      Check(cols.status(), "columns");
      for (const std::string& c : *cols) out->cells.emplace_back(table, c);
    }
    return out;
  }();
  return *t;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 3) return 0;
  const Template& t = GetTemplate();
  const auto& [table, column] = t.cells[data[0] % t.cells.size()];
  const int row = data[1] % 16;
  const int type = data[2] % 5;
  const absl::Span<const uint8_t> value(data + 3, size - 3);

  const std::string path = Dir() + "/work.db";
  fs::remove(path + "-wal");
  fs::remove(path + "-shm");
  fs::copy_file(t.path, path, fs::copy_options::overwrite_existing);
  {
    auto db = storage::Database::Open(path, {});
    if (!db.ok()) std::abort();
    // Foreign keys stay as SqliteStore sets them; a change they refuse is
    // simply not made.
    auto st = db->Prepare("UPDATE " + table + " SET " + column +
                          " = ? WHERE rowid = (SELECT rowid FROM " + table +
                          " ORDER BY rowid LIMIT 1 OFFSET " +
                          std::to_string(row) + ")");
    if (!st.ok()) return 0;  // e.g. a WITHOUT ROWID table
    const std::string text(value.begin(), value.end());
    int64_t i = 0;
    double d = 0;
    std::memcpy(&i, value.data(), std::min(value.size(), sizeof(i)));
    std::memcpy(&d, value.data(), std::min(value.size(), sizeof(d)));
    switch (type) {
      case 0:
        st->BindBlob(1, value);
        break;
      case 1:
        st->Bind(1, absl::string_view(text));
        break;
      case 2:
        st->Bind(1, i);
        break;
      case 3:
        st->Bind(1, d);
        break;
      case 4:
        st->BindNull(1);
        break;
    }
    (void)st->Run();
  }
  storage::StoreOptions o;
  o.path = path;
  o.synchronous = storage::Synchronous::kNormal;
  auto store = storage::SqliteStore::Open(o);
  if (!store.ok()) return 0;
  engine::MapEngine engine(store->get());
  auto opened = engine.Open();
  if (opened.ok() && opened->unavailable.empty()) {
    (void)engine.Describe(MapId("m"));
  }
  return 0;
}
