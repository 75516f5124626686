#ifndef TOPOMAP_EVAL_EXPERIMENT_UTIL_H_
#define TOPOMAP_EVAL_EXPERIMENT_UTIL_H_

#include <string>
#include <vector>

#include "nlohmann/json.hpp"

namespace topomap::eval {

// What the experiments share when they name maps and summarise results.

// The median of `v` (the mean of the two middle values for an even
// count); 0 for an empty vector.
double Median(std::vector<double> v);

// {"min", "median", "max"} of `v`; null for an empty vector.
nlohmann::json Spread(const std::vector<double>& v);

// "eval-<experiment>-<n>", n counting up from 1 over the process, so that
// no two experiments of one topomap_eval run share a map. Not thread-safe.
std::string NewMapId(const std::string& experiment);

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_EXPERIMENT_UTIL_H_
