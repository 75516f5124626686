#include "client/timestamps_file.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace topomap::client {
namespace {

namespace fs = std::filesystem;

bool IsImageName(const std::string& name) {
  const std::string ext =
      absl::AsciiStrToLower(fs::path(name).extension().string());
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png";
}

}  // namespace

absl::StatusOr<int64_t> SecondsToMicros(absl::string_view text) {
  const auto bad = [&](absl::string_view why) {
    return absl::InvalidArgumentError(
        absl::StrCat("timestamp '", text, "': ", why));
  };
  const size_t dot = text.find('.');
  absl::string_view whole = text.substr(0, dot);
  absl::string_view frac =
      dot == absl::string_view::npos ? "" : text.substr(dot + 1);
  if (whole.empty()) return bad("want seconds such as 1305031102.175304");
  for (char c : whole) {
    if (!absl::ascii_isdigit(c)) {
      return bad("want seconds >= 0: digits, optionally '.' and decimals");
    }
  }
  if (whole.size() > 12) return bad("more than 12 digits of seconds");
  if (dot != absl::string_view::npos && frac.empty()) {
    return bad("a '.' must be followed by decimals");
  }
  if (frac.size() > 9) return bad("at most 9 decimals");
  for (char c : frac) {
    if (!absl::ascii_isdigit(c)) {
      return bad("want seconds >= 0: digits, optionally '.' and decimals");
    }
  }
  int64_t us = 0;
  for (char c : whole) us = us * 10 + (c - '0');
  us *= 1000000;
  int64_t f = 0;
  for (size_t i = 0; i < 6; ++i) {
    f = f * 10 + (i < frac.size() ? frac[i] - '0' : 0);
  }
  if (frac.size() > 6 && frac[6] >= '5') ++f;  // half up
  return us + f;
}

std::string MicrosToSeconds(int64_t us) {
  const char* sign = us < 0 ? "-" : "";
  const uint64_t a = us < 0 ? -static_cast<uint64_t>(us) : us;
  return absl::StrFormat("%s%d.%06d", sign, a / 1000000, a % 1000000);
}

absl::StatusOr<std::vector<TimestampedImage>> ParseTimestamps(
    absl::string_view text, const std::string& name,
    const std::string& image_dir, const std::string& list_dir) {
  std::vector<TimestampedImage> out;
  int line_no = 0;
  std::string previous;  // the last timestamp's text, for messages
  for (absl::string_view raw : absl::StrSplit(text, '\n')) {
    ++line_no;
    absl::string_view line = absl::StripAsciiWhitespace(raw);
    if (line.empty() || line[0] == '#') continue;
    const auto bad = [&](const std::string& why) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s:%d: %s", name, line_no, why));
    };
    std::vector<absl::string_view> fields =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (fields.size() != 2) {
      return bad(absl::StrFormat("want `TIMESTAMP FILENAME` (2 fields), got %d",
                                 fields.size()));
    }
    absl::StatusOr<int64_t> us = SecondsToMicros(fields[0]);
    if (!us.ok()) return bad(std::string(us.status().message()));
    if (!out.empty() && *us <= out.back().timestamp_us) {
      return bad(absl::StrFormat("timestamps must increase: %s is not after %s",
                                 fields[0], previous));
    }
    const std::string file(fields[1]);
    if (!IsImageName(file)) {
      return bad(
          absl::StrCat("'", file, "' is not a .jpg, .jpeg or .png file name"));
    }
    std::error_code ec;
    std::string path;
    if (fs::path(file).is_absolute()) {
      if (fs::is_regular_file(file, ec)) path = file;
    } else {
      for (const std::string& dir : {image_dir, list_dir}) {
        const std::string p = (fs::path(dir) / file).string();
        if (fs::is_regular_file(p, ec)) {
          path = p;
          break;
        }
      }
    }
    if (path.empty()) {
      return absl::NotFoundError(
          absl::StrFormat("%s:%d: no image '%s' (looked in %s and %s)", name,
                          line_no, file, image_dir, list_dir));
    }
    previous = std::string(fields[0]);
    out.push_back({*us, std::move(path), line_no});
  }
  if (out.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(name,
                     ": lists no images (want `TIMESTAMP FILENAME` "
                     "lines)"));
  }
  return out;
}

absl::StatusOr<std::vector<TimestampedImage>> ReadTimestampsFile(
    const std::string& list_path, const std::string& image_dir) {
  std::ifstream in(list_path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat("cannot read ", list_path));
  }
  std::stringstream s;
  s << in.rdbuf();
  std::string dir = fs::path(list_path).parent_path().string();
  if (dir.empty()) dir = ".";
  return ParseTimestamps(s.str(), list_path, image_dir, dir);
}

}  // namespace topomap::client
