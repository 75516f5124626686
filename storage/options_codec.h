#ifndef TOPOMAP_STORAGE_OPTIONS_CODEC_H_
#define TOPOMAP_STORAGE_OPTIONS_CODEC_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/engine/engine_types.h"

namespace topomap::storage {

// A stable text form of the option structs, stored in maps.options and
// sensors.config: one "key=value" line per field, keys are the dotted field
// paths (e.g. "odometry.motion.min_inliers"), in a fixed order. Doubles are
// written with %.17g and floats with %.9g, so decoding gives the same bits
// back; bools are 0/1; enums are their underlying integer (the enumerators'
// order is therefore part of the storage format); the camera's distortion
// array is five keys distortion.0 .. distortion.4.
//
// Decoding is forward and backward compatible: unknown keys are ignored
// (written by a newer build), missing keys keep the struct's default
// (written by an older build). A malformed line or value is InvalidArgument.
//
// SensorConfig::id is NOT part of the text (it is the sensors.id column):
// DecodeSensorConfig returns an empty id.
//
// Thread-safe (pure functions).
std::string EncodeMapOptions(const engine::MapOptions& options);
absl::StatusOr<engine::MapOptions> DecodeMapOptions(absl::string_view text);

std::string EncodeSensorConfig(const engine::SensorConfig& config);
absl::StatusOr<engine::SensorConfig> DecodeSensorConfig(absl::string_view text);

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_OPTIONS_CODEC_H_
