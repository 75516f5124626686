#ifndef TOPOMAP_CORE_GCS_GCS_VALIDATOR_H_
#define TOPOMAP_CORE_GCS_GCS_VALIDATOR_H_

#include <vector>

#include "absl/status/status.h"
#include "core/gcs/gcs_types.h"

namespace topomap::gcs {

// Checks a cell graph given as values (a GcsState's nodes): unique
// non-negative ids; prototypes of `dimension` floats; neighbour lists
// strictly ascending (so no duplicate edges), without self-loops, naming
// only cells in `nodes`, and symmetric; and, once there are three or more
// cells, every cell in at least one triangle (Fritzke's structure is made
// of 2-simplices). Returns OK or FailedPrecondition describing the first
// violation found (cells in the given order). O(sum of degree^2 log degree).
absl::Status ValidateCellGraph(int dimension, const std::vector<Node>& nodes);

// The same checks over pointers (used by ValidateGraph on a live network).
absl::Status ValidateCellGraph(int dimension,
                               const std::vector<const Node*>& nodes);

// ValidateGraph(const GrowingCellStructures&) is declared in
// growing_cell_structures.h and defined in gcs_validator.cc.

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_GCS_VALIDATOR_H_
