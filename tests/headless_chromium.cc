#include "tests/headless_chromium.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

namespace topomap::tests {

using nlohmann::json;

std::string HeadlessChromium::Find() {
  for (const char* p : {"/usr/bin/chromium", "/usr/lib/chromium/chromium"}) {
    if (access(p, X_OK) == 0) return p;
  }
  return "";
}

absl::StatusOr<std::unique_ptr<HeadlessChromium>> HeadlessChromium::Start(
    int width, int height) {
  const std::string binary = Find();
  if (binary.empty()) return absl::NotFoundError("chromium is not installed");
  std::unique_ptr<HeadlessChromium> c(new HeadlessChromium());
  char tmpl[] = "/tmp/topomap-chromium-XXXXXX";
  if (mkdtemp(tmpl) == nullptr) return absl::InternalError("mkdtemp failed");
  c->profile_ = tmpl;
  int to[2], from[2];
  if (pipe2(to, O_CLOEXEC) != 0 || pipe2(from, O_CLOEXEC) != 0) {
    return absl::InternalError("pipe failed");
  }
  const std::vector<std::string> args = {
      binary,
      "--headless",
      "--no-sandbox",
      "--disable-gpu",
      "--no-first-run",
      "--no-default-browser-check",
      "--disable-extensions",
      "--hide-scrollbars",
      "--remote-debugging-pipe",
      absl::StrCat("--user-data-dir=", c->profile_),
      absl::StrCat("--window-size=", width, ",", height),
      "about:blank"};
  const std::string log = c->profile_ + "/chromium.log";
  // Built before fork: the child of a threaded process must not allocate.
  std::vector<char*> argv;
  for (const std::string& a : args)
    argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0) return absl::InternalError("fork failed");
  if (pid == 0) {
    // fds 3 and 4 for the browser; moved above them first so that a pipe
    // end that already is 3 or 4 is not closed by the other's dup2.
    const int in = fcntl(to[0], F_DUPFD, 10);
    const int out = fcntl(from[1], F_DUPFD, 10);
    dup2(in, 3);
    dup2(out, 4);
    const int devnull = open("/dev/null", O_RDONLY);
    dup2(devnull, 0);
    const int logfd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    dup2(logfd, 1);
    dup2(logfd, 2);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(to[0]);
  close(from[1]);
  c->pid_ = pid;
  c->to_browser_ = to[1];
  c->from_browser_ = from[0];
  // The browser answers once it is up.
  auto version = c->Call("Browser.getVersion", json::object(), false);
  if (!version.ok()) return version.status();
  return c;
}

HeadlessChromium::~HeadlessChromium() {
  if (pid_ > 0) {
    const std::string close_msg =
        json{{"id", next_id_++}, {"method", "Browser.close"}}.dump();
    (void)!write(to_browser_, close_msg.c_str(), close_msg.size() + 1);
    int status = 0;
    bool exited = false;
    for (int i = 0; i < 100 && !exited; ++i) {  // up to 10 s
      exited = waitpid(pid_, &status, WNOHANG) == pid_;
      if (!exited) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (!exited) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
    }
  }
  if (to_browser_ >= 0) close(to_browser_);
  if (from_browser_ >= 0) close(from_browser_);
  if (!profile_.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(profile_, ec);
  }
}

absl::StatusOr<json> HeadlessChromium::Call(const std::string& method,
                                            const json& params, bool on_page) {
  const int id = next_id_++;
  json msg{{"id", id}, {"method", method}, {"params", params}};
  if (on_page) msg["sessionId"] = session_;
  const std::string text = msg.dump();
  // Including the terminating NUL.
  if (write(to_browser_, text.c_str(), text.size() + 1) !=
      static_cast<ssize_t>(text.size() + 1)) {
    return absl::UnavailableError("cannot write to chromium");
  }
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (true) {
    for (size_t end = buffer_.find('\0'); end != std::string::npos;
         end = buffer_.find('\0')) {
      json reply = json::parse(buffer_.substr(0, end), nullptr, false);
      buffer_.erase(0, end + 1);
      if (reply.is_discarded() || !reply.contains("id") || reply["id"] != id) {
        continue;  // an event, or a reply to something else
      }
      if (reply.contains("error")) {
        return absl::InternalError(
            absl::StrCat(method, ": ", reply["error"].dump()));
      }
      return reply["result"];
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      return absl::DeadlineExceededError(
          absl::StrCat(method, ": no reply from chromium"));
    }
    pollfd p{from_browser_, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char chunk[65536];
    const ssize_t n = read(from_browser_, chunk, sizeof(chunk));
    if (n <= 0) return absl::UnavailableError("chromium closed the pipe");
    buffer_.append(chunk, n);
  }
}

absl::Status HeadlessChromium::Open(const std::string& url) {
  auto target = Call("Target.createTarget", {{"url", url}}, false);
  if (!target.ok()) return target.status();
  auto attached =
      Call("Target.attachToTarget",
           {{"targetId", (*target)["targetId"]}, {"flatten", true}}, false);
  if (!attached.ok()) return attached.status();
  session_ = (*attached)["sessionId"];
  return absl::OkStatus();
}

absl::StatusOr<json> HeadlessChromium::Evaluate(const std::string& expression) {
  auto r = Call("Runtime.evaluate",
                {{"expression", expression}, {"returnByValue", true}}, true);
  if (!r.ok()) return r.status();
  if (r->contains("exceptionDetails")) {
    return absl::InternalError((*r)["exceptionDetails"].dump());
  }
  const json& result = (*r)["result"];
  return result.contains("value") ? result["value"] : json();
}

absl::StatusOr<std::string> HeadlessChromium::Screenshot() {
  auto r = Call("Page.captureScreenshot", {{"format", "png"}}, true);
  if (!r.ok()) return r.status();
  std::string png;
  if (!absl::Base64Unescape((*r)["data"].get<std::string>(), &png)) {
    return absl::InternalError("screenshot: bad base64");
  }
  return png;
}

}  // namespace topomap::tests
