#ifndef TOPOMAP_CLIENT_FILE_STORAGE_PARSER_H_
#define TOPOMAP_CLIENT_FILE_STORAGE_PARSER_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace topomap::client {

// One value of a parsed file: a scalar, a sequence or a map, with the line
// it starts on (1-based) for error messages.
struct FileStorageNode {
  enum class Type { kNone, kInt, kReal, kString, kSeq, kMap };

  Type type = Type::kNone;
  int64_t line = 0;
  int64_t integer = 0;  // kInt
  double real = 0;      // kInt (the same value) and kReal
  std::string string;   // kString
  // The node's type tag: YAML `!!opencv-matrix`, JSON `"type_id":
  // "opencv-matrix"`, XML `type_id="opencv-matrix"`; "" when none.
  std::string tag;
  // A sequence keeps its elements in `numbers` while every one is a number
  // (8 bytes a value, not a node; a matrix's data), else in `items`; one of
  // the two is empty.
  std::vector<double> numbers;
  std::vector<FileStorageNode> items;
  struct Member;                // a key and its value
  std::vector<Member> members;  // kMap, in the file's order

  bool IsNumber() const { return type == Type::kInt || type == Type::kReal; }
  // Elements of a sequence (numbers and items together).
  int64_t size() const {
    return static_cast<int64_t>(numbers.size() + items.size());
  }
  // The member `key` of a map, or nullptr.
  const FileStorageNode* Find(absl::string_view key) const;
};

struct FileStorageNode::Member {
  std::string key;
  FileStorageNode value;
};

// Bounds on what FileStorageParser reads; every one is checked before the
// memory it guards is taken.
struct FileStorageLimits {
  // Bytes of text (after gunzip).
  int64_t max_bytes = int64_t{256} << 20;
  // Bytes of one line, its newline excluded.
  int64_t max_line_bytes = int64_t{16} << 20;
  // Nested sequences and maps (the descriptor format needs 5: the top
  // map, `frames`, a frame, a matrix, its data).
  int max_depth = 16;
  // Nodes other than the numbers of an all-number sequence (about 200
  // bytes each; a frame takes about 20).
  int64_t max_nodes = int64_t{4} << 20;

  // Every bound > 0; max_depth <= 1000 (the parser recurses once a level).
  bool IsValid() const {
    return max_bytes > 0 && max_line_bytes > 0 && max_depth > 0 &&
           max_depth <= 1000 && max_nodes > 0;
  }
};

// A parser of our own for the text OpenCV's cv::FileStorage writes, so that
// no input can make the console crash or hang in OpenCV 4.6's parsers
// (fuzz/descriptor_file_fuzzer found both). It reads the subset
// cv::FileStorage and cv2.FileStorage write, and the same typed by hand:
//
//  * YAML: `%` directives and a `---` line before the content, block maps
//    (`key: value`, nested by indentation, spaces only), block sequences
//    (`- value`, `- key: value` opening a map), flow sequences and maps
//    (`[ 1, 2 ]`, `{ a: 1 }`, over several lines), plain, "double" and
//    'single' quoted scalars on one line, `!!tag`s, `#` comments;
//  * JSON: objects, arrays, strings, numbers (and OpenCV's `.Nan`, `.Inf`);
//    a `"type_id"` member is the object's tag;
//  * XML: `<opencv_storage>` holding elements; an element holds either
//    elements (a map; a sequence when they are all `<_>`) or text, which is
//    blank-separated scalars (one: a scalar; more: a sequence); the
//    `type_id` attribute is its tag; `&lt;`-style entities, comments.
//
// The format is read by content: text whose first non-blank byte is `<` is
// XML, `{` JSON, anything else YAML. A plain scalar is an integer, a real
// (C syntax, `.Nan`, `.Inf`, `-.Inf`) or else a string; a quoted one is
// always a string.
//
// Errors are InvalidArgument "line N: <the rule broken>": a NUL byte, a
// line, the text, the nesting or the node count beyond `limits`, and
// anything outside the subset. The work is linear in the text's size.
//
// Thread-safe: no state is shared between calls.
class FileStorageParser {
 public:
  static absl::StatusOr<FileStorageNode> Parse(
      absl::string_view text, const FileStorageLimits& limits = {});
};

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_FILE_STORAGE_PARSER_H_
