#ifndef TOPOMAP_CLIENT_DESCRIPTOR_FILE_H_
#define TOPOMAP_CLIENT_DESCRIPTOR_FILE_H_

#include <cstdint>
#include <map>
#include <memory>
#include <opencv2/core/persistence.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "topomap/v1/topomap.pb.h"

namespace topomap::client {

namespace v1 = ::topomap::v1;

// Frames of ready-made descriptors kept in an OpenCV FileStorage file, so a
// robot's own feature pipeline (C++ cv::FileStorage, Python
// cv2.FileStorage) can feed a map without images. YAML, JSON or XML, each
// optionally gzip-compressed; docs/CONSOLE.md has the full format and
// examples. In short:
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
//       descriptors: !!opencv-matrix   # required: N x D, uint8 ("u") or
//         rows: 2                      # float ("f"; "d" is narrowed to
//         cols: 4                      # float32)
//         dt: u
//         data: [ 1, 2, 3, 4, 5, 6, 7, 8 ]
//       altitude: 2.5          # optional: camera altitude, metres, > 0
//       pose_prior: [ 0.5, 0., 0. ]   # optional: x, y metres, heading
//                              # rad; or a 3-element matrix (Python)
//
// Any other key is an error, so a misspelt key never silently drops data.
//
// Thread-compatible: use from one thread at a time (cv::FileStorage
// promises no more for concurrent reads of one parse tree).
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

  // Parses the file and checks every frame, so a bad frame is reported
  // before anything is sent. `default_sensor` is the sensor of frames for
  // which neither the frame nor the file names one. NotFound when the file
  // does not exist or cannot be read; InvalidArgument naming the frame and
  // the key for anything else (not FileStorage syntax, no `frames`
  // sequence, a missing or non-matrix `descriptors`, more than 4096
  // columns, multi-channel descriptors, an unsupported element type, NaN
  // or Inf, keypoints not N x 2 or not one per descriptor, an unknown key,
  // a matrix whose rows x cols x channels is not the number of its data
  // values, or text that OpenCV 4.6's parsers are known to crash or hang
  // on: a NUL byte, an XML attribute without a value, a YAML line that
  // starts with `---` and holds more than blanks).
  static absl::StatusOr<DescriptorFile> Open(const std::string& path,
                                             const std::string& default_sensor);

  // Number of frames, >= 1.
  int64_t size() const { return static_cast<int64_t>(frames_.size()); }

  // Frame `index` in [0, size()), decoded again from the parsed file (Open
  // keeps the parse tree, not the converted frames, so memory stays one
  // copy of the file). OutOfRange outside [0, size()).
  absl::StatusOr<Frame> Read(int64_t index) const;

  // Every sensor the frames name, with the descriptor dimension of its
  // frames (Open rejects one sensor with two dimensions).
  const std::map<std::string, int>& dimensions() const { return dimensions_; }

 private:
  DescriptorFile() = default;

  std::string path_;
  std::string default_sensor_;
  // The parse tree; FileNodes point into it, so it never moves.
  std::unique_ptr<cv::FileStorage> storage_;
  std::vector<cv::FileNode> frames_;
  std::map<std::string, int> dimensions_;
};

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_DESCRIPTOR_FILE_H_
