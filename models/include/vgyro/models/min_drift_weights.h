// vgyro/models/min_drift_weights.h: the minimum-drift weights c = M^-1 1 / (1'M^-1 1) (paper Eq. 43),
// computed in one place for the whole library (the OLC fuser, the calibration result, the model's
// bounds 1/(1'Q^-1 1) and 1/(1'R^-1 1)), with one singularity rule (docs/theory.md §6).
//
// Rule, from one LDLT factorisation of the symmetric part (M + M')/2, pivots d:
//   kInvalidArgument     M empty, not square or not finite.
//   kFailedPrecondition  singular: no factorisation or min |d| <= 1e-14 max |d| (message: "<what> is singular").
//   kFailedPrecondition  indefinite: a pivot d < 0 (the pivots' signs are M's inertia, Sylvester), unless
//                        options.indefinite == IndefiniteMatrix::kAllow. For an indefinite M the formula is a
//                        stationary point of c'Mc on 1'c = 1, not its minimum, and c'Mc can be negative; only
//                        the paper-mode comparison (Algorithm 2 as published) asks for it.
//   kFailedPrecondition  1'M^-1 1 not finite, or <= 0 (kRefuse), or == 0 (kAllow).
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(vgyro::MinimumDrift md, vgyro::MinimumDriftWeights(model.Q()));
//   double drift = 1.0 / md.ones_inv_ones;   // = md.weights' Q md.weights
#ifndef VGYRO_MODELS_MIN_DRIFT_WEIGHTS_H_
#define VGYRO_MODELS_MIN_DRIFT_WEIGHTS_H_

#include <string>

#include <Eigen/Core>

#include "vgyro/core/status.h"

namespace vgyro {

enum class IndefiniteMatrix { kRefuse, kAllow };

struct MinimumDriftOptions {
  IndefiniteMatrix indefinite = IndefiniteMatrix::kRefuse;
  std::string what = "Q";  // the matrix's name in messages
  std::string hint;        // appended to failure messages, e.g. " (use olc-pinv or olc-reg)"
};

struct MinimumDrift {
  Eigen::VectorXd weights;     // c, sums to 1
  double ones_inv_ones = 0.0;  // 1'M^-1 1 (the minimum drift is its inverse)
};

StatusOr<MinimumDrift> MinimumDriftWeights(const Eigen::MatrixXd& M, const MinimumDriftOptions& options = {});

}  // namespace vgyro

#endif  // VGYRO_MODELS_MIN_DRIFT_WEIGHTS_H_
