#ifndef TOPOMAP_CORE_ENGINE_FRAME_DIGEST_H_
#define TOPOMAP_CORE_ENGINE_FRAME_DIGEST_H_

#include <cstdint>
#include <vector>

#include "core/engine/engine_types.h"

namespace topomap::engine {

// A 64-bit digest of what a frame observed (issue 14 item 9): per
// observation, in order, its sensor id, encoded image bytes, descriptor
// matrix (rows, columns, float bits), keypoints and altitude, each with its
// length, chained through XXH64 (core/common/xxhash64.h). The same
// observations give the same digest in every build and on every machine;
// the timestamp and pose prior are left out, so a resend whose client
// stamped it again is still recognised as the same frame.
//
// MapEngine keeps it with each frame's result, and the store with each
// logged frame (the image itself is never stored), so that the same
// (vehicle, run, sequence) with other content is refused instead of being
// answered as a duplicate. Hashing costs about what reading the bytes
// does (a 20 KB JPEG: microseconds). Thread-safe (a pure function).
uint64_t FrameDigest(const std::vector<SensorObservation>& observations);

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_FRAME_DIGEST_H_
