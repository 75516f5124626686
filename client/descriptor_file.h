#ifndef TOPOMAP_CLIENT_DESCRIPTOR_FILE_H_
#define TOPOMAP_CLIENT_DESCRIPTOR_FILE_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/file_storage_parser.h"
#include "topomap/v1/topomap.pb.h"

namespace topomap::client {

namespace v1 = ::topomap::v1;

// Frames of ready-made descriptors kept in an OpenCV FileStorage file, so a
// robot's own feature pipeline (C++ cv::FileStorage, Python
// cv2.FileStorage) can feed a map without images. YAML, JSON or XML, each
// optionally gzip-compressed; docs/CONSOLE.md has the full format and
// examples. The text is read by FileStorageParser (our own bounded parser
// of the subset cv::FileStorage writes; client/file_storage_parser.h), not
// by OpenCV's parsers, which crash or hang on some malformed files. In
// short:
//
//   %YAML:1.0
//   ---
//   sensor: cam                # optional: the sensor of frames naming none
//   frames:
//     - timestamp: 12.25       # optional: seconds, >= 0
//       sensor: cam            # optional: this frame's sensor
//       keypoints: !!opencv-matrix     # optional: N x 2 (or N x 1, 2
//         rows: 2                      # channels) pixels, x right, y down;
//         cols: 2                      # any numeric type
//         dt: f
//         data: [ 10., 20., 30., 40. ]
//       descriptors: !!opencv-matrix   # required: N x D, uint8 ("u",
//         rows: 2                      # integers 0..255) or float ("f";
//         cols: 4                      # "d" is narrowed to float32)
//         dt: u
//         data: [ 1, 2, 3, 4, 5, 6, 7, 8 ]
//       altitude: 2.5          # optional: camera altitude, metres, > 0
//       pose_prior: [ 0.5, 0., 0. ]   # optional: x, y metres, heading
//                              # rad; or a 3-element matrix (Python)
//
// Any other key is an error, so a misspelt key never silently drops data.
//
// Thread-compatible: const methods may run at once; Open is a factory.
class DescriptorFile {
 public:
  // One frame as the Ingest rpc carries it (vehicle and sequence unset).
  struct Frame {
    std::string sensor_id;
    int64_t timestamp_us = 0;  // 0 when the file gives none
    v1::Observation observation;
    bool has_pose_prior = false;
    v1::Pose2d pose_prior;
  };

  // True when `path` ends in .yml, .yaml, .json or .xml, optionally
  // followed by .gz (case-insensitive): the names cv::FileStorage reads.
  static bool HasDescriptorFileName(const std::string& path);

  // Bounds on the file (FileStorageLimits, client/file_storage_parser.h):
  // 256 MiB of text after gunzip, 16 MiB a line, 16 levels of nesting, 4 Mi
  // values besides matrix data.
  using Limits = FileStorageLimits;

  // Parses the file and checks every frame, so a bad frame is reported
  // before anything is sent. `default_sensor` is the sensor of frames for
  // which neither the frame nor the file names one. NotFound when the file
  // does not exist or cannot be read; InvalidArgument for anything else,
  // naming the line and the rule: beyond `limits`, not gzip or text of the
  // format (a NUL byte, a syntax error: "not a valid OpenCV FileStorage
  // file: line 4: ..."), no `frames` sequence, a missing or non-matrix
  // `descriptors`, more than 4096 columns, multi-channel descriptors, an
  // unsupported element type, uint8 values outside 0..255, NaN or Inf,
  // keypoints not N x 2 or not one per descriptor, an unknown key, or a
  // matrix whose rows x cols x channels is not the number of its data
  // values ("line 7: frame 0: descriptors ...").
  static absl::StatusOr<DescriptorFile> Open(const std::string& path,
                                             const std::string& default_sensor,
                                             const Limits& limits = {});

  // Number of frames, >= 1.
  int64_t size() const { return static_cast<int64_t>(frames_.size()); }

  // Frame `index` in [0, size()) (Open converted every frame: uint8 and
  // float32 values take less memory than their text). OutOfRange outside
  // [0, size()).
  absl::StatusOr<Frame> Read(int64_t index) const;

  // Every sensor the frames name, with the descriptor dimension of its
  // frames (Open rejects one sensor with two dimensions).
  const std::map<std::string, int>& dimensions() const { return dimensions_; }

 private:
  DescriptorFile() = default;

  std::string path_;
  std::vector<Frame> frames_;
  std::map<std::string, int> dimensions_;
};

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_DESCRIPTOR_FILE_H_
