#ifndef TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_OPTIONS_H_
#define TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_OPTIONS_H_

#include <limits>

#include "absl/status/status.h"

namespace topomap::optimization {

// The robust loss put on every loop-closure residual (after its switch, see
// PoseGraphOptions::switchable_loops). Odometry edges are always plain least
// squares: they are the graph's backbone and are never outliers.
enum class RobustLoss {
  kNone,    // plain squared error
  kHuber,   // quadratic up to `loop_loss_scale` sigma, linear beyond
  kCauchy,  // log(1 + e^2 / scale^2): gives up on errors far beyond scale
};

// How OptimizePoseGraph treats the graph. Defaults are for the place graph of
// one map: places some tens of centimetres to metres apart, odometry and
// loop covariances in metres and radians. Validate() once, then pass by
// const reference.
struct PoseGraphOptions {
  // --- False-loop guard ---------------------------------------------------
  // Switchable constraints (Suenderhauf and Protzel, "Switchable Constraints
  // for Robust Pose Graph SLAM", IROS 2012): every loop edge gets a switch
  // variable s that scales its whitened residual, psi(s) = s (the linear
  // switch function, s bounded to [0, 1]), and a switch prior residual
  // sqrt(Xi) * (1 - s) (prior value gamma = 1). A loop that disagrees with
  // the rest of the graph costs less switched off than kept, so the
  // optimiser turns it off instead of folding the map. When false, every
  // loop counts in full, guarded by the odometry check, the chi^2 gate and
  // the loss only.
  bool switchable_loops = true;
  // Xi, the information of the switch prior. A loop costs Xi / 2 switched
  // off, and about chi^2 / 2 kept on, chi^2 being its disagreement with the
  // odometry under the odometry's own covariance: Xi is the disagreement a
  // true loop may have. The paper's 1 assumes a calibrated odometry; ours is
  // 10, so that a loop 3.8 sigma out (a 40-place square whose heading
  // drifted 0.24 rad against a stated 0.06) is kept. Measured with every
  // other default, on 960 scenes of a 40-place square (30 seeds, drift 0 to
  // 0.24 rad, one true loop and one false loop between places at least 3
  // apart) and 270 of a 100-place one (drift to 0.6 rad): Xi = 1 lost 64
  // and 30 true loops, Xi = 10 none; neither accepted a false loop
  // (pose_graph_2d_test's GuardHoldsOverSeedsAndFalseLoops is a smaller set
  // of the same kind). Must be finite and > 0.
  double switch_prior_information = 10.0;
  // Before the switched solve, solves with a Cauchy loss on the loops and
  // no switches, from the input poses; the switches then start from their
  // solution. Switches decided at the dead-reckoned poses turn true loops
  // off: a loop 1 m out after a 40-place square is 50 sigma out there,
  // although closing it costs the odometry little, and Levenberg-Marquardt
  // takes the cheap way (switch to 0) and stays in that minimum
  // (pose_graph_2d_test, WithoutTheWarmStartTheTrueLoopIsSwitchedOff).
  // Cauchy's pull on an error e falls as 1/e, so a drifted true loop (tens
  // of sigma) pulls the map closed while a wrong place (hundreds) barely
  // moves it; the switches then judge each loop at that solution. Only with
  // switchable_loops.
  bool cauchy_warm_start = true;
  // The warm start's final Cauchy scale, in sigma of each loop's
  // covariance. Must be finite and > 0.
  double warm_start_loss_scale = 3.0;
  // The warm start is graduated (as in graduated non-convexity, Yang et
  // al., "Graduated Non-Convexity for Robust Spatial Perception", RA-L
  // 2020): `warm_start_steps` solves at 3^(steps-1), ..., 3, 1 times
  // warm_start_loss_scale, each from the one before. A wider scale first
  // lets a loop that drift put far out pull the map before the loss gives
  // up on large errors, but lets a false loop pull too: on the 270
  // 100-place scenes without the odometry check, 1, 2 and 4 steps lost 33,
  // 3 and 18 true loops and accepted 0, 0 and 11 false ones. Must be >= 1.
  int warm_start_steps = 2;

  // First of all, each loop between two places of one vehicle is checked
  // against the odometry chain between them (odometry_chain_check.h): one
  // whose chi^2 against the chain's prediction and covariance exceeds this
  // takes no part in the optimisation. A loose gate (10 sigma): it rules out
  // what the odometry makes impossible and leaves the rest to the switches.
  // In the sweeps above, true loops reached 21 (40 places) and 56 (100
  // places, 6 sigma of drift), false ones no less than 822 and 176. Without
  // it the switches lost 3 of the 270 long loops to a false one. Loops
  // between vehicles are not checked. Infinity disables it. Must be > 0.
  double odometry_chi2_gate = 100.0;

  // --- Classification and refinement --------------------------------------
  // A loop edge is accepted when its switch ends the switched solve at or
  // above this value and its squared Mahalanobis error there is at most
  // `loop_chi2_gate`. In [0, 1].
  double min_switch_to_accept = 0.5;
  // Squared Mahalanobis error (3 degrees of freedom) above which a loop edge
  // is rejected even with its switch on; 16.27 is chi^2(3) at 99.9%.
  // Must be > 0 (infinity disables the gate).
  double loop_chi2_gate = 16.27;
  // After classification, solve again with the rejected loop edges removed
  // and the accepted ones unswitched (s = 1), from the switched solution. The
  // result then owes nothing to a rejected loop, not even the small pull of
  // a switch that is almost off.
  bool refine_without_rejected = true;

  // --- Loss ----------------------------------------------------------------
  RobustLoss loop_loss = RobustLoss::kHuber;
  // The loss's scale, in sigma of the loop's own covariance. Must be > 0.
  double loop_loss_scale = 3.0;

  // --- Solver ----------------------------------------------------------------
  // Levenberg-Marquardt iterations per solve. Must be >= 1.
  int max_iterations = 100;
  // Ceres' relative cost-change tolerance. Must be > 0.
  double function_tolerance = 1e-6;
  // Ceres' relative step and gradient tolerances. Must be > 0.
  double parameter_tolerance = 1e-8;
  double gradient_tolerance = 1e-10;

  // The solver always runs single-threaded, with sparse normal Cholesky and a
  // problem built in input order, so that the same input gives the same
  // output bit for bit (replay). There is no option to change that.

  // InvalidArgument naming the first field out of range.
  absl::Status Validate() const;
};

}  // namespace topomap::optimization

#endif  // TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_OPTIONS_H_
