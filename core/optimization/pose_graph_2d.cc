#include "core/optimization/pose_graph_2d.h"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "core/optimization/odometry_chain_check.h"
#include "core/optimization/se2_residual.h"

namespace topomap::optimization {
namespace {

using PoseBlock = std::array<double, 3>;  // x, y, heading

// The input, checked and turned into dense indices.
struct Graph {
  std::vector<PoseBlock> initial;                 // by node index
  std::vector<int> from, to;                      // by constraint
  std::vector<Eigen::Matrix3d> sqrt_information;  // L^T, by constraint
  std::vector<int> loops;  // constraint indices, in order
};

bool Finite(const Pose2d& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.heading);
}

// L^T with information = L L^T, or why there is none.
absl::StatusOr<Eigen::Matrix3d> SqrtInformation(const Eigen::Matrix3d& info,
                                                int index) {
  if (!info.allFinite()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "constraint ", index, ": information matrix is not finite"));
  }
  const double scale = info.cwiseAbs().maxCoeff();
  if (!((info - info.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "constraint ", index, ": information matrix is not symmetric"));
  }
  Eigen::LLT<Eigen::Matrix3d> llt(info);
  if (scale == 0.0 || llt.info() != Eigen::Success ||
      !(llt.matrixL().toDenseMatrix().diagonal().minCoeff() > 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("constraint ", index,
                     ": information matrix is not positive "
                     "definite"));
  }
  return Eigen::Matrix3d(llt.matrixU());
}

absl::StatusOr<Graph> CheckGraph(const std::vector<PoseGraphNode>& nodes,
                                 const std::vector<PoseConstraint>& edges) {
  if (nodes.empty()) return absl::InvalidArgumentError("pose graph: no nodes");
  Graph g;
  absl::flat_hash_map<int64_t, int> index_of;
  index_of.reserve(nodes.size());
  g.initial.reserve(nodes.size());
  for (int i = 0; i < static_cast<int>(nodes.size()); ++i) {
    const PoseGraphNode& n = nodes[i];
    if (!index_of.emplace(n.id.value(), i).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("pose graph: place ", n.id.value(), " appears twice"));
    }
    if (!Finite(n.pose)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "pose graph: place ", n.id.value(), " has a non-finite pose"));
    }
    g.initial.push_back({n.pose.x, n.pose.y, n.pose.heading});
  }
  if (edges.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("pose graph: ", nodes.size(),
                     " places and no constraints, nothing to optimise"));
  }
  g.from.reserve(edges.size());
  g.to.reserve(edges.size());
  g.sqrt_information.reserve(edges.size());
  for (int i = 0; i < static_cast<int>(edges.size()); ++i) {
    const PoseConstraint& e = edges[i];
    const auto a = index_of.find(e.from.value());
    const auto b = index_of.find(e.to.value());
    if (a == index_of.end() || b == index_of.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("constraint ", i, ": place ",
                       (a == index_of.end() ? e.from : e.to).value(),
                       " is not a node of the graph"));
    }
    if (a->second == b->second) {
      return absl::InvalidArgumentError(absl::StrCat(
          "constraint ", i, ": joins place ", e.from.value(), " to itself"));
    }
    if (!Finite(e.measurement)) {
      return absl::InvalidArgumentError(
          absl::StrCat("constraint ", i, ": non-finite measurement"));
    }
    TOPOMAP_ASSIGN_OR_RETURN(Eigen::Matrix3d sqrt_info,
                             SqrtInformation(e.information, i));
    g.from.push_back(a->second);
    g.to.push_back(b->second);
    g.sqrt_information.push_back(sqrt_info);
    if (e.kind == ConstraintKind::kLoop) g.loops.push_back(i);
  }
  return g;
}

// Union-find over node indices, for the gauge of each connected component.
class Components {
 public:
  explicit Components(int n) : parent_(n) {
    std::iota(parent_.begin(), parent_.end(), 0);
  }
  int Find(int x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  void Join(int a, int b) {
    a = Find(a);
    b = Find(b);
    // The smaller index becomes the root: the result does not depend on the
    // order the edges were joined in.
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }

 private:
  std::vector<int> parent_;
};

// How a solve treats the loop edges it uses.
enum class LoopMode {
  kWarmStart,  // Cauchy loss at `cauchy_scale`, no switches
  kSwitched,   // switch and prior, options.loop_loss on top
  kPlain,      // options.loop_loss only (the switch is taken as 1)
};

// One Ceres solve over the constraints with use[i] true, from `poses`; the
// switches (by loop, in g.loops order) are read and written in kSwitched.
struct SolveStats {
  double initial_cost = 0.0, final_cost = 0.0;
  int iterations = 0;
  bool converged = false;
};

absl::StatusOr<SolveStats> Solve(
    const Graph& g, const std::vector<PoseGraphNode>& nodes,
    const std::vector<PoseConstraint>& edges, const std::vector<bool>& use,
    LoopMode mode, double cauchy_scale, const PoseGraphOptions& options,
    std::vector<PoseBlock>& poses, std::vector<double>& switches) {
  const int n = static_cast<int>(poses.size());
  ceres::Problem::Options problem_options;
  ceres::Problem problem(problem_options);

  // Parameter blocks first, in node order, so that the problem's layout (and
  // with it every floating-point sum) depends on the input order alone.
  std::vector<bool> touched(n, false);
  for (size_t i = 0; i < edges.size(); ++i) {
    if (!use[i]) continue;
    touched[g.from[i]] = touched[g.to[i]] = true;
  }
  for (int i = 0; i < n; ++i) {
    if (touched[i]) problem.AddParameterBlock(poses[i].data(), 3);
  }

  size_t loop = 0;
  for (size_t i = 0; i < edges.size(); ++i) {
    const bool is_loop = edges[i].kind == ConstraintKind::kLoop;
    double* s = nullptr;
    if (is_loop) s = &switches[loop++];
    if (!use[i]) continue;
    double* a = poses[g.from[i]].data();
    double* b = poses[g.to[i]].data();
    if (!is_loop) {
      problem.AddResidualBlock(internal::Se2Residual::Create(
                                   edges[i].measurement, g.sqrt_information[i]),
                               nullptr, a, b);
      continue;
    }
    ceres::LossFunction* loss = nullptr;
    if (mode == LoopMode::kWarmStart) {
      loss = new ceres::CauchyLoss(cauchy_scale);
    } else if (options.loop_loss == RobustLoss::kHuber) {
      loss = new ceres::HuberLoss(options.loop_loss_scale);
    } else if (options.loop_loss == RobustLoss::kCauchy) {
      loss = new ceres::CauchyLoss(options.loop_loss_scale);
    }
    if (mode == LoopMode::kSwitched) {
      problem.AddResidualBlock(internal::SwitchedSe2Residual::Create(
                                   edges[i].measurement, g.sqrt_information[i]),
                               loss, a, b, s);
      problem.AddResidualBlock(
          internal::SwitchPrior::Create(options.switch_prior_information),
          nullptr, s);
      problem.SetParameterLowerBound(s, 0, 0.0);
      problem.SetParameterUpperBound(s, 0, 1.0);
    } else {
      problem.AddResidualBlock(internal::Se2Residual::Create(
                                   edges[i].measurement, g.sqrt_information[i]),
                               loss, a, b);
    }
  }

  // The gauge: user-fixed nodes, and the first node of every component that
  // has none.
  Components components(n);
  for (size_t i = 0; i < edges.size(); ++i) {
    if (use[i]) components.Join(g.from[i], g.to[i]);
  }
  std::vector<char> component_fixed(n, 0);
  for (int i = 0; i < n; ++i) {
    if (touched[i] && nodes[i].fixed) component_fixed[components.Find(i)] = 1;
  }
  for (int i = 0; i < n; ++i) {
    if (!touched[i]) continue;
    char& root_fixed = component_fixed[components.Find(i)];
    if (nodes[i].fixed || !root_fixed) {
      problem.SetParameterBlockConstant(poses[i].data());
      root_fixed = 1;
    }
  }

  // Fixed, single-threaded options: replay must give the same poses bit for
  // bit. Eigen's sparse Cholesky rather than CHOLMOD keeps the result
  // independent of which BLAS the machine has installed.
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  solver_options.num_threads = 1;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.parameter_tolerance = options.parameter_tolerance;
  solver_options.gradient_tolerance = options.gradient_tolerance;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  std::string why;
  if (!solver_options.IsValid(&why)) {
    return absl::InternalError(absl::StrCat("ceres options: ", why));
  }

  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  if (summary.termination_type == ceres::FAILURE ||
      summary.termination_type == ceres::USER_FAILURE) {
    return absl::InternalError(
        absl::StrCat("pose graph solve failed: ", summary.message));
  }
  SolveStats stats;
  stats.initial_cost = summary.initial_cost;
  stats.final_cost = summary.final_cost;
  stats.iterations = static_cast<int>(summary.iterations.size());
  stats.converged = summary.termination_type == ceres::CONVERGENCE;
  return stats;
}

double Chi2(const Graph& g, const std::vector<PoseConstraint>& edges, int i,
            const std::vector<PoseBlock>& poses) {
  internal::Se2Residual residual(edges[i].measurement, g.sqrt_information[i]);
  Eigen::Vector3d e;
  residual.Error(poses[g.from[i]].data(), poses[g.to[i]].data(), e);
  return e.dot(edges[i].information * e);
}

// The odometry chain's verdict on each loop (in g.loops order): chi^2 of
// the loop against the chain joining its places, or -1 when no chain of
// forward odometry edges (from -> to, the first out of each place) joins
// them. O(nodes) to find the chains, then O(places between) per loop.
std::vector<double> OdometryChi2(const Graph& g,
                                 const std::vector<PoseConstraint>& edges) {
  const int n = static_cast<int>(g.initial.size());
  std::vector<int> next_edge(n, -1);
  std::vector<char> has_incoming(n, 0);
  for (size_t i = 0; i < edges.size(); ++i) {
    if (edges[i].kind != ConstraintKind::kOdometry) continue;
    if (next_edge[g.from[i]] >= 0) continue;
    next_edge[g.from[i]] = static_cast<int>(i);
    has_incoming[g.to[i]] = 1;
  }
  // Chains from their heads; a node on none (or on a cycle) keeps -1.
  std::vector<int> chain(n, -1), position(n, -1);
  for (int head = 0; head < n; ++head) {
    if (has_incoming[head] || next_edge[head] < 0) continue;
    int at = head;
    for (int k = 0; at >= 0 && chain[at] < 0; ++k) {
      chain[at] = head;
      position[at] = k;
      at = next_edge[at] >= 0 ? g.to[next_edge[at]] : -1;
    }
  }
  std::vector<internal::ChainStep> steps;
  const auto collect = [&](int a, int b) {
    steps.clear();
    for (int at = a; at != b;) {
      const int e = next_edge[at];
      steps.push_back({edges[e].measurement, edges[e].information.inverse()});
      at = g.to[e];
    }
  };
  std::vector<double> out;
  out.reserve(g.loops.size());
  for (int l : g.loops) {
    const int a = g.from[l], b = g.to[l];
    if (chain[a] < 0 || chain[a] != chain[b]) {
      out.push_back(-1.0);
      continue;
    }
    const Eigen::Matrix3d loop_cov = edges[l].information.inverse();
    internal::ChainPrediction predicted;
    if (position[a] < position[b]) {
      collect(a, b);
      predicted = internal::ComposeChain(steps);
    } else {
      collect(b, a);
      predicted = internal::InvertPrediction(internal::ComposeChain(steps));
    }
    out.push_back(
        internal::LoopChi2(predicted, edges[l].measurement, loop_cov));
  }
  return out;
}

}  // namespace

absl::StatusOr<PoseGraphResult> OptimizePoseGraph(
    const std::vector<PoseGraphNode>& nodes,
    const std::vector<PoseConstraint>& constraints,
    const PoseGraphOptions& options) {
  TOPOMAP_RETURN_IF_ERROR(options.Validate());
  TOPOMAP_ASSIGN_OR_RETURN(const Graph g, CheckGraph(nodes, constraints));
  const auto start = std::chrono::steady_clock::now();

  PoseGraphResult result;
  PoseGraphSummary& summary = result.summary;
  std::vector<PoseBlock> poses = g.initial;
  std::vector<double> switches(g.loops.size(), 1.0);
  std::vector<bool> use(constraints.size(), true);
  const auto run = [&](LoopMode mode, double cauchy_scale) -> absl::Status {
    TOPOMAP_ASSIGN_OR_RETURN(const SolveStats stats,
                             Solve(g, nodes, constraints, use, mode,
                                   cauchy_scale, options, poses, switches));
    if (summary.solves++ == 0) summary.initial_cost = stats.initial_cost;
    summary.final_cost = stats.final_cost;
    summary.iterations += stats.iterations;
    summary.converged = stats.converged;
    return absl::OkStatus();
  };

  // The odometry check first: a loop the chain between its places rules out
  // takes no part in any solve.
  const std::vector<double> odometry_chi2 = OdometryChi2(g, constraints);
  std::vector<bool> ruled_out(g.loops.size(), false);
  int candidates = 0;
  for (size_t k = 0; k < g.loops.size(); ++k) {
    ruled_out[k] = odometry_chi2[k] > options.odometry_chi2_gate;
    use[g.loops[k]] = !ruled_out[k];
    candidates += ruled_out[k] ? 0 : 1;
  }
  const bool has_loops = candidates > 0;
  if (has_loops && options.switchable_loops && options.cauchy_warm_start) {
    // Graduated: each scale a third of the one before, down to
    // warm_start_loss_scale, each solve starting from the last.
    for (int step = options.warm_start_steps - 1; step >= 0; --step) {
      TOPOMAP_RETURN_IF_ERROR(
          run(LoopMode::kWarmStart,
              options.warm_start_loss_scale * std::pow(3.0, step)));
    }
  }
  TOPOMAP_RETURN_IF_ERROR(run(has_loops && options.switchable_loops
                                  ? LoopMode::kSwitched
                                  : LoopMode::kPlain,
                              0.0));

  result.loops.reserve(g.loops.size());
  for (size_t k = 0; k < g.loops.size(); ++k) {
    LoopClosureReport report;
    report.constraint_index = g.loops[k];
    report.odometry_chi2 = odometry_chi2[k];
    report.switch_value = ruled_out[k] ? 0.0 : switches[k];
    report.chi2_judged = Chi2(g, constraints, g.loops[k], poses);
    report.chi2_final = report.chi2_judged;
    report.accepted = !ruled_out[k] &&
                      switches[k] >= options.min_switch_to_accept &&
                      report.chi2_judged <= options.loop_chi2_gate;
    use[g.loops[k]] = report.accepted;
    result.loops.push_back(report);
  }

  // The refinement starts from the switched solution: a rejected loop
  // weighed only s^2 there (about 1e-12 for the tests' false loops), so it
  // is already near the optimum without them and takes a few iterations (2
  // at 10k places in bench/optimization_bench).
  if (options.refine_without_rejected && has_loops) {
    TOPOMAP_RETURN_IF_ERROR(run(LoopMode::kPlain, 0.0));
    for (LoopClosureReport& report : result.loops) {
      report.chi2_final = Chi2(g, constraints, report.constraint_index, poses);
    }
  }
  for (const LoopClosureReport& report : result.loops) {
    ++(report.accepted ? summary.loops_accepted : summary.loops_rejected);
  }

  result.nodes = nodes;
  for (size_t i = 0; i < nodes.size(); ++i) {
    result.nodes[i].pose = {poses[i][0], poses[i][1], WrapAngle(poses[i][2])};
  }
  summary.solve_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  return result;
}

}  // namespace topomap::optimization
