// Predicted drift efficiency of the OLC weights of an estimated Q (vgyro/calib/fit.h).
#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include <Eigen/Cholesky>

#include "vgyro/calib/fit.h"

namespace vgyro {

int VechIndex(int i, int j, int g) {
  if (i < j) std::swap(i, j);
  return j * g - j * (j - 1) / 2 + (i - j);
}

namespace {

// The pieces of the second-order expansion of the OLC drift (docs/calibration.md §10) at q: the weights c,
// s = 1'Q^-1 1, M = Q^-1 - Q^-1 1 1'Q^-1 / s and Cov(dQ c) from the covariance of vech(dQ).
struct DriftExpansion {
  Eigen::VectorXd c;
  double s = 0.0;
  Eigen::MatrixXd m, cov_qc;
};

StatusOr<DriftExpansion> ExpandDrift(const Eigen::MatrixXd& q, const Eigen::MatrixXd& vech_cov, const char* what) {
  const int g = static_cast<int>(q.rows());
  const int p = g * (g + 1) / 2;
  if (vech_cov.rows() != p || vech_cov.cols() != p || !vech_cov.allFinite()) {
    return InvalidArgumentError(std::string(what) + ": the covariance must be g(g+1)/2 square and finite");
  }
  DriftExpansion e;
  VGYRO_ASSIGN_OR_RETURN(e.c, OlcWeights(q));
  Eigen::LDLT<Eigen::MatrixXd> ldlt(0.5 * (q + q.transpose()));
  const Eigen::VectorXd qi1 = ldlt.solve(Eigen::VectorXd::Ones(g));
  e.s = qi1.sum();
  // M = Q^-1 - Q^-1 1 1' Q^-1 / s.
  e.m = ldlt.solve(Eigen::MatrixXd::Identity(g, g)) - qi1 * qi1.transpose() / e.s;
  // (dQ c)_i = sum_j dQ_ij c_j: B maps vech(dQ) to dQ c.
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(g, p);
  for (int j = 0; j < g; ++j) {
    for (int i = j; i < g; ++i) {
      const int v = VechIndex(i, j, g);
      b(i, v) += e.c(j);
      if (i != j) b(j, v) += e.c(i);
    }
  }
  e.cov_qc = b * vech_cov * b.transpose();
  return e;
}

}  // namespace

StatusOr<double> PredictedDriftEfficiency(const Eigen::MatrixXd& q, const Eigen::MatrixXd& vech_cov) {
  VGYRO_ASSIGN_OR_RETURN(DriftExpansion e, ExpandDrift(q, vech_cov, "predicted efficiency"));
  const double loss = e.s * (e.m.cwiseProduct(e.cov_qc)).sum();  // s tr(M Cov(dQ c)), both symmetric
  if (!std::isfinite(loss)) return FailedPreconditionError("predicted efficiency: not finite");
  return 1.0 - loss;
}

std::string PredictedEfficiencyNote(double predicted_efficiency, double record_duration_s) {
  // 0 is "unknown" in CalibrationResult and the model's fit block.
  if (!std::isfinite(predicted_efficiency) || predicted_efficiency == 0.0 ||
      predicted_efficiency >= kPredictedEfficiencyReliable) {
    return "";
  }
  std::ostringstream os;
  os.precision(3);
  const double loss = 1.0 - predicted_efficiency;
  if (predicted_efficiency > 0.0) {
    os << "predicted efficiency E[eff] = " << predicted_efficiency << " is a rough figure: its first-order loss "
       << loss << " is above " << 1.0 - kPredictedEfficiencyReliable
       << ", where the neglected O(loss^2) terms matter (the realized efficiency may differ by several hundredths)";
  } else {
    os << "no predicted efficiency: its first-order loss s tr(M Cov(dQ c)) = " << loss
       << " is above 1, so the expansion means nothing; the record is far too short to resolve the OLC weights";
  }
  if (record_duration_s > 0.0) {
    os << "; E[eff] = 0.95 needs about " << RecordDurationForEfficiency(record_duration_s, predicted_efficiency, 0.95)
       << " s of record (the loss falls as 1/duration)";
  }
  return os.str();
}

StatusOr<OlcDriftPrediction> PredictOlcDrift(const Eigen::MatrixXd& q, const Eigen::MatrixXd& vech_cov) {
  VGYRO_ASSIGN_OR_RETURN(DriftExpansion e, ExpandDrift(q, vech_cov, "OLC drift prediction"));
  OlcDriftPrediction out;
  out.in_sample = 1.0 / e.s;
  // Var(c' dQ c) = c' Cov(dQ c) c (c' dQ c = c' (dQ c)).
  out.in_sample_stderr = std::sqrt(std::max(0.0, e.c.dot(e.cov_qc * e.c)));
  out.excess = std::max(0.0, (e.m.cwiseProduct(e.cov_qc)).sum());  // tr(M C) >= 0 (M, C PSD)
  out.predicted = out.in_sample + 2.0 * out.excess;
  // e = c'x - 2 (x'Mx - tr(MC)), x = dQ c ~ N(0, C): Var = c'Cc + 8 tr((MC)^2) (the cross term is an odd moment).
  const Eigen::MatrixXd mc = e.m * e.cov_qc;
  const double var = out.in_sample_stderr * out.in_sample_stderr + 8.0 * (mc.cwiseProduct(mc.transpose())).sum();
  out.predicted_stderr = std::sqrt(std::max(0.0, var));
  if (!std::isfinite(out.predicted) || !std::isfinite(out.predicted_stderr)) {
    return FailedPreconditionError("OLC drift prediction: not finite");
  }
  return out;
}

double RecordDurationForEfficiency(double duration_s, double predicted_efficiency, double target_efficiency) {
  const double loss = 1.0 - predicted_efficiency, want = 1.0 - target_efficiency;
  if (!(want > 0.0) || !(duration_s > 0.0)) return 0.0;
  if (!(loss > 0.0)) return duration_s;  // already at (or numerically above) the limit
  return duration_s * loss / want;
}

}  // namespace vgyro
