#ifndef TOPOMAP_EVAL_REVISIT_ORACLE_H_
#define TOPOMAP_EVAL_REVISIT_ORACLE_H_

#include <vector>

#include "absl/status/statusor.h"
#include "eval/scene/scenario.h"

namespace topomap::eval {

// Which revisit frames a localiser could localise at all, judged by an
// oracle that knows where each frame is: the frame's dense texture
// (features::MakeDenseTexture) registered to the texture of the first
// pass's frame nearest to it in truth, at the true heading change and
// altitude ratio (features::RegisterDenseNear), and the registration within
// kOracleToleranceM of the truth. In water murky enough, stretches of sand
// give neither key points nor texture a frame can be registered by, even
// to the frame before it; no method localises those, and the evaluation
// reports the service's revisits both over all frames and over these.
//
// One entry per frame of `vehicle`: true for a frame of a later pass the
// oracle registers; false for the rest (first pass included). Pure
// function of the scenario.
inline constexpr double kOracleToleranceM = 0.05;

absl::StatusOr<std::vector<bool>> SeeableRevisits(const Scenario& scenario,
                                                  int vehicle);

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_REVISIT_ORACLE_H_
