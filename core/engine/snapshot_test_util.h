#ifndef TOPOMAP_CORE_ENGINE_SNAPSHOT_TEST_UTIL_H_
#define TOPOMAP_CORE_ENGINE_SNAPSHOT_TEST_UTIL_H_

// Test-only: comparing two exports of a map bit for bit (replay after a
// restore must give the same map). Included by tests in core/ and storage/.

#include <gtest/gtest.h>

#include <cstring>

#include "core/engine/map_snapshot.h"

namespace topomap::engine {

// Floating point bit for bit.
inline bool SameBits(double a, double b) {
  return std::memcmp(&a, &b, sizeof(double)) == 0;
}

// Two exports of a map hold the same cells, places and vehicles, floating
// point bit for bit.
inline void ExpectSameSnapshot(const MapSnapshot& x, const MapSnapshot& y) {
  ASSERT_EQ(x.sensors.size(), y.sensors.size());
  for (size_t s = 0; s < x.sensors.size(); ++s) {
    const gcs::GcsState& g = x.sensors[s].gcs;
    const gcs::GcsState& h = y.sensors[s].gcs;
    ASSERT_EQ(g.nodes.size(), h.nodes.size());
    EXPECT_EQ(g.next_id, h.next_id);
    EXPECT_EQ(g.signals, h.signals);
    for (size_t i = 0; i < g.nodes.size(); ++i) {
      const gcs::Node& m = g.nodes[i];
      const gcs::Node& n = h.nodes[i];
      ASSERT_EQ(m.id, n.id);
      EXPECT_TRUE(m.prototype == n.prototype) << m.id;
      EXPECT_TRUE(SameBits(m.position.x(), n.position.x())) << m.id;
      EXPECT_TRUE(SameBits(m.position.y(), n.position.y())) << m.id;
      EXPECT_TRUE(SameBits(m.signal_counter, n.signal_counter)) << m.id;
      EXPECT_TRUE(SameBits(m.error, n.error)) << m.id;
      EXPECT_EQ(m.neighbours, n.neighbours) << m.id;
    }
  }
  ASSERT_EQ(x.places.size(), y.places.size());
  for (size_t i = 0; i < x.places.size(); ++i) {
    EXPECT_EQ(x.places[i].id, y.places[i].id);
    EXPECT_TRUE(SameBits(x.places[i].pose.x, y.places[i].pose.x));
    EXPECT_TRUE(SameBits(x.places[i].pose.y, y.places[i].pose.y));
  }
  ASSERT_EQ(x.vehicles.size(), y.vehicles.size());
  for (size_t i = 0; i < x.vehicles.size(); ++i) {
    const VehicleSnapshot& v = x.vehicles[i];
    const VehicleSnapshot& w = y.vehicles[i];
    EXPECT_EQ(v.id, w.id);
    EXPECT_EQ(v.placed, w.placed);
    EXPECT_EQ(v.tracking.state, w.tracking.state);
    EXPECT_TRUE(SameBits(v.pose.x, w.pose.x)) << v.id;
    EXPECT_TRUE(SameBits(v.pose.y, w.pose.y)) << v.id;
    EXPECT_TRUE(SameBits(v.pose.heading, w.pose.heading)) << v.id;
    EXPECT_TRUE(SameBits(v.position_variance, w.position_variance)) << v.id;
  }
}

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_SNAPSHOT_TEST_UTIL_H_
