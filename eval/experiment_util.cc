#include "eval/experiment_util.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace topomap::eval {

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

nlohmann::json Spread(const std::vector<double>& v) {
  if (v.empty()) return nullptr;
  return {{"min", *std::min_element(v.begin(), v.end())},
          {"median", Median(v)},
          {"max", *std::max_element(v.begin(), v.end())}};
}

std::string NewMapId(const std::string& experiment) {
  static int counter = 0;
  return absl::StrCat("eval-", experiment, "-", ++counter);
}

}  // namespace topomap::eval
