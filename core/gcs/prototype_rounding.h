#ifndef TOPOMAP_CORE_GCS_PROTOTYPE_ROUNDING_H_
#define TOPOMAP_CORE_GCS_PROTOTYPE_ROUNDING_H_

#include <cstdint>

#include "core/common/ids.h"
#include "core/gcs/gcs_options.h"

namespace topomap::gcs {

// Rounds w[0, n) in place onto the grid of `precision` (a no-op for
// kFloat32) by `rounding`; `key` (a cell id) feeds kDithered's hash. A
// pure function of its arguments: the same call gives the same bits on
// every run. Values already on the grid are unchanged (idempotent), NaN is
// left as it is. Thread-safe.
void RoundPrototype(PrototypePrecision precision, PrototypeRounding rounding,
                    uint64_t key, float* w, int n);

// The key of a cell's rounding in the frame at `timestamp`.
inline uint64_t DitherKey(NodeId cell, int64_t timestamp) {
  return static_cast<uint64_t>(cell.value()) * 0x9e3779b97f4a7c15ull ^
         static_cast<uint64_t>(timestamp);
}

// One value, as RoundPrototype rounds component `j` of cell `key`.
float RoundValue(PrototypePrecision precision, PrototypeRounding rounding,
                 uint64_t key, int j, float v);

// Bytes one prototype component takes at `precision` (4, 2, 1).
int BytesPerComponent(PrototypePrecision precision);

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_PROTOTYPE_ROUNDING_H_
