#ifndef TOPOMAP_CORE_GCS_GCS_TYPES_H_
#define TOPOMAP_CORE_GCS_GCS_TYPES_H_

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <vector>

#include "core/common/ids.h"

namespace topomap::gcs {

// One cell of the network. Plain value; thread-compatible.
struct Node {
  NodeId id;
  Eigen::VectorXf prototype;  // descriptor-space weight w (dimension floats)
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // world, metres
  int64_t win_count = 0;  // observations this cell won
  // Fritzke's local signal counter tau (+1 per win, decayed by (1 - beta)
  // per signal), relative to the network's lazy decay scale: tau =
  // signal_counter * GcsState::counter_scale
  // (GrowingCellStructures::SignalCounter).
  double signal_counter = 0.0;
  // Sum of squared distances of the inputs it won, saturating at
  // kMaxCellError (so it stays finite whatever the inputs).
  double error = 0.0;
  int64_t last_update = 0;  // timestamp of the last frame that changed it
  std::vector<NodeId> neighbours;  // topological edges, ascending, no dups
};

// An id above every cell's: no bound on which cells a search or a weight
// applies to.
inline constexpr NodeId kAnyNode{std::numeric_limits<int64_t>::max()};

// Where Node::error saturates.
inline constexpr double kMaxCellError = 1e300;

// Best and second-best cell of one query, squared Euclidean distance (eq. 1).
// `second` is NodeId(-1) with +inf distance when the network has < 2 cells
// (and `best` likewise when it is empty).
struct BmuMatch {
  int query = 0;  // row of the query matrix
  NodeId best{-1};
  float best_distance2 = std::numeric_limits<float>::infinity();
  NodeId second{-1};
  float second_distance2 = std::numeric_limits<float>::infinity();
};

// What one Train() call did.
struct TrainSummary {
  int signals = 0;  // input rows presented
  // Per input row, the cell that owns the observation afterwards: the
  // winner, or the cell created from the row (initial simplex, second-paper
  // rule).
  std::vector<NodeId> winners;
  std::vector<NodeId> inserted;  // created cells, in creation order
  std::vector<NodeId> removed;   // deleted cells, in deletion order
  // Mean squared distance between each input and its winner at the moment
  // it was presented (before any insertion it caused); rows that built the
  // initial simplex are not counted. 0 when no row was counted.
  double quantization_error = 0.0;
};

enum class TrainMode {
  kGrow,       // adapt (eq. 4) + counters + positions + insertion + deletion
  kAdaptOnly,  // eq. 4 only: prototypes move, nothing else changes
};

// The whole network as values, for exact persistence: restoring it with
// GrowingCellStructures::FromState and continuing to train gives the same
// bits as never having stopped.
struct GcsState {
  int dimension = 0;
  std::vector<Node> nodes;  // ascending id
  int64_t next_id = 0;      // id of the next cell created; > every node id
  int64_t signals = 0;      // kGrow signals so far (lambda / deletion clock)
  // Lazy decay: true counter = node.signal_counter * counter_scale. In
  // (0, 1]: folded back to 1 only when it underflows 1e-100, so an exported
  // state generally holds a scale below 1. States written before the scale
  // was kept (counters true, scale 1) read the same.
  double counter_scale = 1.0;
};

// What changed in a network since the last
// GrowingCellStructures::TakeChanges (or since it was made or restored with
// FromState), for incremental checkpoints: applying it to the state as it
// was then gives ExportState() of now, bit for bit.
struct GcsChanges {
  int dimension = 0;
  int64_t next_id = 0;  // GcsState's scalars as they are now
  int64_t signals = 0;
  double counter_scale = 1.0;
  // Each fold of the lazy decay since (GcsState::counter_scale back to 1),
  // in order: every cell's signal_counter was multiplied by it then. Apply
  // them, in order, to the cells that are not in `changed`.
  std::vector<double> counter_folds;
  // Cells created or changed since (any field but only the position, an
  // edge to or from them), as they are now, ascending id; neighbours
  // complete.
  std::vector<Node> changed;
  // Cells whose position alone changed since (fusion, a loop closure,
  // which moves every cell with its anchor place), with the position of
  // now, ascending id; none of them in `changed`. 24 bytes a cell instead
  // of a whole Node, so that a loop closure over a large map stays cheap
  // to take.
  std::vector<std::pair<NodeId, Eigen::Vector2d>> moved;
  // Cells removed since, ascending; may name cells created since.
  std::vector<NodeId> removed;
};

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_GCS_TYPES_H_
