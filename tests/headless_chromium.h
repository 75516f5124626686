#ifndef TOPOMAP_TESTS_HEADLESS_CHROMIUM_H_
#define TOPOMAP_TESTS_HEADLESS_CHROMIUM_H_

#include <sys/types.h>

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace topomap::tests {

// Debian's chromium, headless, driven over the Chrome DevTools Protocol on
// a pipe (--remote-debugging-pipe: NUL-terminated JSON messages on fds 3
// and 4, as Puppeteer's pipe transport), so no WebSocket client is needed.
// One page (tab) at a time. Not thread-safe.
class HeadlessChromium {
 public:
  // The chromium binary, or "" when it is not installed.
  static std::string Find();

  // Starts chromium with a fresh profile in a temporary folder, a window of
  // width x height CSS pixels, and --no-sandbox (tests run as root in CI).
  static absl::StatusOr<std::unique_ptr<HeadlessChromium>> Start(
      int width = 1280, int height = 800);
  // Closes the browser (Browser.close, then SIGKILL if it lingers) and
  // removes the profile.
  ~HeadlessChromium();

  // Opens `url` in a new tab and attaches to it; later calls act on it.
  absl::Status Open(const std::string& url);
  // Runtime.evaluate of `expression` in the page: its value (returnByValue),
  // or Internal with the exception's text.
  absl::StatusOr<nlohmann::json> Evaluate(const std::string& expression);
  // Page.captureScreenshot: PNG bytes of the viewport.
  absl::StatusOr<std::string> Screenshot();

 private:
  HeadlessChromium() = default;
  // Sends one command (on the tab's session when `on_page`) and waits at
  // most 60 s for its reply, skipping events; its "result", or the error.
  absl::StatusOr<nlohmann::json> Call(const std::string& method,
                                      const nlohmann::json& params,
                                      bool on_page);

  pid_t pid_ = -1;
  int to_browser_ = -1;    // its fd 3
  int from_browser_ = -1;  // its fd 4
  std::string buffer_;     // bytes read past the last whole message
  int next_id_ = 1;
  std::string session_;
  std::string profile_;
};

}  // namespace topomap::tests

#endif  // TOPOMAP_TESTS_HEADLESS_CHROMIUM_H_
