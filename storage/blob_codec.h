#ifndef TOPOMAP_STORAGE_BLOB_CODEC_H_
#define TOPOMAP_STORAGE_BLOB_CODEC_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "core/common/descriptors.h"
#include "core/engine/engine_types.h"
#include "core/engine/perception.h"
#include "core/features/frame_features.h"

namespace topomap::storage {

// Binary forms of the arrays stored in BLOB columns. Everything is little
// endian regardless of the host; floats are IEEE-754 binary32 copied bit for
// bit (denormals, -0.0, NaN payloads survive). Decoders check every length
// and return DataLoss for a truncated or inconsistent blob, never crash.
// Thread-safe (pure functions).

using Blob = std::vector<uint8_t>;

// A prototype: `dimension` float32 values, nothing else (gcs_nodes).
Blob EncodeFloats(absl::Span<const float> values);
absl::StatusOr<std::vector<float>> DecodeFloats(absl::Span<const uint8_t> blob);
// Decodes straight into `out` (which must have blob.size() / 4 elements).
absl::Status DecodeFloatsInto(absl::Span<const uint8_t> blob,
                              absl::Span<float> out);

// int64 / int32 arrays (recent places, odometry inlier history).
Blob EncodeInt64s(absl::Span<const int64_t> values);
absl::StatusOr<std::vector<int64_t>> DecodeInt64s(
    absl::Span<const uint8_t> blob);
Blob EncodeInt32s(absl::Span<const int> values);
absl::StatusOr<std::vector<int>> DecodeInt32s(absl::Span<const uint8_t> blob);
// float64 arrays (a vehicle's tracking state).
Blob EncodeDoubles(absl::Span<const double> values);
absl::StatusOr<std::vector<double>> DecodeDoubles(
    absl::Span<const uint8_t> blob);

// True when every value is a whole number in [0, 255] without a sign bit,
// i.e. uint8 storage gives the same float bits back (SIFT descriptors).
bool FitsUint8(const DescriptorMatrix& descriptors);

// A visual-odometry reference frame: keypoints, descriptors (uint8 when
// FitsUint8, else float32), scales, image size and dense texture (format
// version 2; version 1 blobs, without a texture, still decode).
Blob EncodeFrameFeatures(const features::FrameFeatures& features);
absl::StatusOr<features::FrameFeatures> DecodeFrameFeatures(
    absl::Span<const uint8_t> blob);

// A place view's texture (place_views): format version, then the texture
// as frame blobs hold it (factor, width, height, int8 pixels). An empty
// texture encodes; DecodeTexture gives it back empty.
Blob EncodeTexture(const features::DenseTexture& texture);
absl::StatusOr<features::DenseTexture> DecodeTexture(
    absl::Span<const uint8_t> blob);

// The payload of a logged frame: per observation, the sensor id, its
// altitude, the perceived descriptors (uint8 when FitsUint8, else float32),
// keypoints (float32, 0 rows when the perception has none) and dense texture
// (int8, about 19 KB for a 320 x 240 camera; none for descriptor frames).
// Format version 2; version 1 payloads (without textures) still decode.
// `observations` and `perceptions` are parallel (same size, same order);
// InvalidArgument otherwise.
absl::StatusOr<Blob> EncodeFramePayload(
    absl::Span<const engine::SensorObservation> observations,
    absl::Span<const engine::Perception> perceptions);
// Observations with sensor, descriptors, keypoints, altitude_m and texture
// set and an empty image, ready to be replayed as ready-made descriptors.
absl::StatusOr<std::vector<engine::SensorObservation>> DecodeFramePayload(
    absl::Span<const uint8_t> blob);

// A frame's global-index candidates (engine::GlobalCandidates) as one
// int64 array: the observation count, then per observation its cell count
// and the cells. DataLoss for an array that does not parse so.
Blob EncodeGlobalCandidates(const engine::GlobalCandidates& candidates);
absl::StatusOr<engine::GlobalCandidates> DecodeGlobalCandidates(
    absl::Span<const uint8_t> blob);

// A chunk of cell positions (gcs_positions, docs/STORAGE.md "Cell
// positions in chunks"): the cells of one sensor with ids in
// [chunk * kPositionChunkCells, (chunk + 1) * kPositionChunkCells), slot i
// being the cell chunk * kPositionChunkCells + i. `present` has a flag per
// slot; `xy` holds x, y of every slot (those of absent slots are not
// stored). The blob: format version (uint8), the slot count (uint32, must
// be kPositionChunkCells), a bitmap of the present slots (bit i of byte
// i / 8), then float64 x, y of each present slot in slot order: 16 bytes a
// cell, copied bit for bit.
inline constexpr int kPositionChunkCells = 2048;
struct PositionChunk {
  std::vector<uint8_t> present = std::vector<uint8_t>(kPositionChunkCells);
  std::vector<double> xy = std::vector<double>(2 * kPositionChunkCells);
  bool empty() const;
};
Blob EncodePositionChunk(const PositionChunk& chunk);
absl::StatusOr<PositionChunk> DecodePositionChunk(
    absl::Span<const uint8_t> blob);

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_BLOB_CODEC_H_
