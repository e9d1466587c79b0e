#include "vgyro/models/min_drift_weights.h"

#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>

namespace vgyro {
namespace {

std::string Format(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

}  // namespace

StatusOr<MinimumDrift> MinimumDriftWeights(const Eigen::MatrixXd& M, const MinimumDriftOptions& options) {
  const Eigen::Index g = M.rows();
  const std::string& what = options.what;
  if (g == 0 || M.cols() != g || !M.allFinite()) {
    return InvalidArgumentError(what + " must be square, non-empty and finite" + options.hint);
  }
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(0.5 * (M + M.transpose()));
  const Eigen::VectorXd d = ldlt.vectorD();
  const double dmax = d.cwiseAbs().maxCoeff();
  if (ldlt.info() != Eigen::Success || !(dmax > 0) || !(d.cwiseAbs().minCoeff() > 1e-14 * dmax)) {
    return FailedPreconditionError(what + " is singular, Eq. 43 is undefined" + options.hint);
  }
  const bool allow = options.indefinite == IndefiniteMatrix::kAllow;
  if (!allow && d.minCoeff() < 0.0) {
    return FailedPreconditionError(what + " is indefinite (LDLT pivot " + Format(d.minCoeff()) +
                                   " < 0): Eq. 43 gives no minimum-drift weights" + options.hint);
  }
  const Eigen::VectorXd x = ldlt.solve(Eigen::VectorXd::Ones(g));
  const double s = x.sum();
  if (!x.allFinite() || !std::isfinite(s) || (allow ? s == 0.0 : !(s > 0.0))) {
    return FailedPreconditionError(what + " gives 1'" + what + "^-1 1 = " + Format(s) +
                                   (allow ? " (not usable)" : " <= 0 (not positive definite)") + options.hint);
  }
  return MinimumDrift{Eigen::VectorXd(x / s), s};
}

}  // namespace vgyro
