#ifndef TOPOMAP_CORE_GCS_GCS_OPTIONS_H_
#define TOPOMAP_CORE_GCS_GCS_OPTIONS_H_

#include "absl/status/status.h"

namespace topomap::gcs {

// Which cells an input moves, and by how much (eq. 4 of the first paper,
// "SOM for AUV mapping", section 2.1).
enum class Neighbourhood {
  // Fritzke (TR-93-026): the winner moves by eps_b, its direct topological
  // neighbours by eps_n, nobody else.
  kDirect,
  // Eq. 4, w_j += alpha * h_j * (x - w_j), with alpha = eps_b and
  // h_j = exp(-hops^2 / (2 sigma^2)) over graph hops from the winner, for
  // every cell within gaussian_radius_hops hops (h = 1 at the winner).
  kGaussian,
};

// The partner f of the cell q with the highest signal counter when a cell is
// inserted every lambda signals (eq. 5).
enum class InsertionPartner {
  // First paper 2.2.1: the neighbour of q nearest in descriptor space.
  kNearest,
  // Fritzke: the neighbour of q farthest in descriptor space.
  kFarthest,
};

// How a cell's world position follows the observations it wins.
enum class PositionUpdate {
  // Mean of the positions of the observations the cell won (by win count).
  kRunningMean,
  // Moved toward each won observation's position by position_rate.
  kAdaptive,
};

// The grid prototypes are held on (issue 16 item 3, docs/EVALUATION.md
// "Compact cells"). Every value a prototype takes (a new cell, eq. 4's
// step, eq. 5's midpoint) is rounded onto it; distances are still
// computed in float32. kUint8 is SIFT's own range: integers in [0, 255]
// (larger values clamp to 255, negative ones to 0), for descriptors that
// are non-negative and of about that scale (SIFT L2-normalised * 512).
enum class PrototypePrecision {
  kFloat32,  // no rounding
  kFloat16,  // IEEE binary16 values (10-bit mantissa, |w| <= 65504)
  kUint8,    // integers in [0, 255]
};

// How a value between two grid points is rounded.
enum class PrototypeRounding {
  // To the nearest grid point: an eq. 4 step under half a grid step is
  // lost (eps_n * (x - w) is mostly below 0.5 in SIFT units).
  kNearest,
  // Up with probability equal to the fraction, so that small steps still
  // move a prototype on average. The "random" number is a hash of the
  // cell's id, the component and the bits of the unrounded value: a
  // function of the state and the input only, so replay stays bit-exact.
  kDithered,
};

// Options of a GrowingCellStructures network. Plain value, validated once by
// Validate() (GrowingCellStructures::Create does it). Defaults follow Fritzke
// and the first paper and are valid for 128-D SIFT descriptors.
struct GcsOptions {
  int dimension = 128;   // prototype (descriptor) length, >= 1
  double eps_b = 0.06;   // winner learning rate (eq. 4 alpha), in (0, 1]
  double eps_n = 0.002;  // direct-neighbour learning rate, in [0, 1]
  Neighbourhood neighbourhood = Neighbourhood::kDirect;
  double gaussian_sigma_hops = 1.0;  // kGaussian: sigma of h, in hops, > 0
  int gaussian_radius_hops = 2;      // kGaussian: hops adapted, >= 1
  // A cell is inserted every lambda signals (eq. 5); 0 disables.
  int lambda = 100;
  InsertionPartner partner = InsertionPartner::kNearest;
  // Second paper (II.A): when > 0, an input farther than this (Euclidean,
  // not squared) from its winner becomes a new cell joined to the winner and
  // the winner's closest neighbour. 0 disables.
  double insertion_distance = 0.0;
  // Fraction of the signal counters of q and f handed to the cell inserted
  // between them (Fritzke's redistribution), in [0, 1].
  double alpha = 0.5;
  // Every signal, all signal counters are multiplied by (1 - beta), in [0, 1).
  double beta = 0.0005;
  // Every this many signals the cell with the highest mean distance to its
  // neighbours is deleted with its cascade (first paper 2.2.2). 0 disables.
  int deletion_interval = 0;
  // Node cap: an insertion that would exceed it deletes first. 0 = no cap,
  // otherwise >= 3.
  int max_nodes = 0;
  PositionUpdate position_update = PositionUpdate::kRunningMean;
  double position_rate = 0.1;  // kAdaptive step, in (0, 1]
  // Which values prototypes take (see PrototypePrecision). The store still
  // holds float32: this fixes the accuracy of a compact type, not yet its
  // memory (docs/EVALUATION.md, "Compact cells").
  PrototypePrecision precision = PrototypePrecision::kFloat32;
  PrototypeRounding rounding = PrototypeRounding::kNearest;

  // OK, or InvalidArgument naming the first bad field.
  absl::Status Validate() const;
};

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_GCS_OPTIONS_H_
