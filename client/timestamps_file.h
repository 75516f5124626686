#ifndef TOPOMAP_CLIENT_TIMESTAMPS_FILE_H_
#define TOPOMAP_CLIENT_TIMESTAMPS_FILE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace topomap::client {

// One image of a timestamps file.
struct TimestampedImage {
  int64_t timestamp_us = 0;  // capture time, microseconds
  std::string path;          // the image file, resolved
  int line = 0;              // 1-based line of the timestamps file
};

// A TUM-style list of images with their capture times, as the TUM RGB-D
// benchmark's rgb.txt: one `TIMESTAMP FILENAME` per line, separated by
// spaces or tabs, TIMESTAMP in seconds with up to 9 decimals (e.g.
// 1305031102.175304; kept exactly to the microsecond, rounded half up
// beyond). `#` starts a comment line; blank lines are skipped.
//
// Rules, each error naming the file, the line and the rule
// ("rgb.txt:7: timestamps must increase: 1.5 is not after 2.0"):
//  * exactly two fields;
//  * TIMESTAMP is digits with an optional fraction, >= 0;
//  * timestamps strictly increase from line to line;
//  * FILENAME ends in .jpg, .jpeg or .png (any case) and names a regular
//    file: a relative name is looked up in `image_dir` first, then in the
//    timestamps file's own folder (TUM lists name rgb/..., relative to it);
//  * at least one image.
// InvalidArgument for a broken rule, NotFound for a missing image or an
// unreadable list. The images come back in the file's order.
absl::StatusOr<std::vector<TimestampedImage>> ReadTimestampsFile(
    const std::string& list_path, const std::string& image_dir);

// The same rules on `text` (read from `name`, whose folder is `list_dir`).
absl::StatusOr<std::vector<TimestampedImage>> ParseTimestamps(
    absl::string_view text, const std::string& name,
    const std::string& image_dir, const std::string& list_dir);

// "1305031102.175304" -> 1305031102175304; InvalidArgument (naming the
// rule) for anything but digits with an optional '.' and up to 9 decimals.
absl::StatusOr<int64_t> SecondsToMicros(absl::string_view text);

// 1305031102175304 -> "1305031102.175304" (always six decimals).
std::string MicrosToSeconds(int64_t us);

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_TIMESTAMPS_FILE_H_
