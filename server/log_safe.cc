#include "server/log_safe.h"

#include "absl/strings/str_cat.h"

namespace topomap::server {

std::string LogSafe(absl::string_view text, size_t max_bytes) {
  static constexpr char kHex[] = "0123456789abcdef";
  const absl::string_view kept = text.substr(0, max_bytes);
  std::string out;
  out.reserve(kept.size() + 16);
  for (const char c : kept) {
    const auto b = static_cast<unsigned char>(c);
    if (b == '\\') {
      out += "\\\\";
    } else if (b >= 0x20 && b < 0x7f) {
      out += c;
    } else {
      out += "\\x";
      out += kHex[b >> 4];
      out += kHex[b & 0xf];
    }
  }
  if (text.size() > kept.size()) {
    absl::StrAppend(&out, "...(+", text.size() - kept.size(), " bytes)");
  }
  return out;
}

}  // namespace topomap::server
