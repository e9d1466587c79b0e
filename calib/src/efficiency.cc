// Predicted drift efficiency of the OLC weights of an estimated Q (vgyro/calib/fit.h).
#include <cmath>

#include <Eigen/Cholesky>

#include "vgyro/calib/fit.h"

namespace vgyro {

int VechIndex(int i, int j, int g) {
  if (i < j) std::swap(i, j);
  return j * g - j * (j - 1) / 2 + (i - j);
}

StatusOr<double> PredictedDriftEfficiency(const Eigen::MatrixXd& q, const Eigen::MatrixXd& vech_cov) {
  const int g = static_cast<int>(q.rows());
  const int p = g * (g + 1) / 2;
  if (vech_cov.rows() != p || vech_cov.cols() != p || !vech_cov.allFinite()) {
    return InvalidArgumentError("predicted efficiency: the covariance must be g(g+1)/2 square and finite");
  }
  VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd c, OlcWeights(q));
  Eigen::LDLT<Eigen::MatrixXd> ldlt(0.5 * (q + q.transpose()));
  const Eigen::VectorXd qi1 = ldlt.solve(Eigen::VectorXd::Ones(g));
  const double s = qi1.sum();
  // M = Q^-1 - Q^-1 1 1' Q^-1 / s.
  const Eigen::MatrixXd m = ldlt.solve(Eigen::MatrixXd::Identity(g, g)) - qi1 * qi1.transpose() / s;
  // (dQ c)_i = sum_j dQ_ij c_j: B maps vech(dQ) to dQ c.
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(g, p);
  for (int j = 0; j < g; ++j) {
    for (int i = j; i < g; ++i) {
      const int v = VechIndex(i, j, g);
      b(i, v) += c(j);
      if (i != j) b(j, v) += c(i);
    }
  }
  const Eigen::MatrixXd cov_qc = b * vech_cov * b.transpose();
  const double loss = s * (m.cwiseProduct(cov_qc)).sum();  // s tr(M Cov(dQ c)), both symmetric
  if (!std::isfinite(loss)) return FailedPreconditionError("predicted efficiency: not finite");
  return 1.0 - loss;
}

double RecordDurationForEfficiency(double duration_s, double predicted_efficiency, double target_efficiency) {
  const double loss = 1.0 - predicted_efficiency, want = 1.0 - target_efficiency;
  if (!(want > 0.0) || !(duration_s > 0.0)) return 0.0;
  if (!(loss > 0.0)) return duration_s;  // already at (or numerically above) the limit
  return duration_s * loss / want;
}

}  // namespace vgyro
