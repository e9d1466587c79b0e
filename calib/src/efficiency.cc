// Predicted drift efficiency of the OLC weights of an estimated Q (vgyro/calib/fit.h).
#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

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
  const double loss = e.s * (e.m.cwiseProduct(e.cov_qc)).sum();  // s tr(M Cov(dQ c)) = E[x], both symmetric
  if (!std::isfinite(loss)) return FailedPreconditionError("predicted efficiency: not finite");
  // x = s u'Mu, u = dQ c ~ N(0, C): x = sum_k l_k z_k^2, l_k the eigenvalues of s C^1/2 M C^1/2 (>= 0).
  const int g = static_cast<int>(q.rows());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ec(0.5 * (e.cov_qc + e.cov_qc.transpose()));
  const Eigen::MatrixXd ch = ec.eigenvectors() * ec.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() *
                             ec.eigenvectors().transpose();
  const Eigen::MatrixXd a = e.s * ch * (0.5 * (e.m + e.m.transpose())) * ch;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ea(a, Eigen::EigenvaluesOnly);
  if (ea.info() != Eigen::Success || !ea.eigenvalues().allFinite()) {
    return FailedPreconditionError("predicted efficiency: not finite");
  }
  const Eigen::VectorXd l = ea.eigenvalues().cwiseMax(0.0);
  // E[1/(1+x)] = int_0^inf e^-t E[e^-tx] dt = int_0^inf e^-t prod_k (1 + 2 t l_k)^-1/2 dt. With t = e^v the
  // integrand e^(v - e^v) prod(...) is smooth and decays double-exponentially at both ends, where the
  // trapezoidal rule converges geometrically: step 0.02 over v in [-40, 4.5] (t = e^4.5 = 90: e^-t < 1e-39;
  // below e^-40 the integrand is < 1e-17) is exact to rounding.
  double sum = 0.0;
  const double h = 0.02;
  for (double v = -40.0; v <= 4.5; v += h) {
    const double t = std::exp(v);
    double log_mgf = 0.0;
    for (int k = 0; k < g; ++k) log_mgf -= 0.5 * std::log1p(2.0 * t * l(k));
    sum += std::exp(v - t + log_mgf);
  }
  const double eff = h * sum;
  if (!std::isfinite(eff)) return FailedPreconditionError("predicted efficiency: not finite");
  return eff;
}

std::string PredictedEfficiencyNote(double predicted_efficiency, double record_duration_s) {
  // 0 is "unknown" in CalibrationResult and the model's fit block.
  if (!std::isfinite(predicted_efficiency) || predicted_efficiency == 0.0 ||
      predicted_efficiency >= kPredictedEfficiencyReliable) {
    return "";
  }
  std::ostringstream os;
  os.precision(3);
  if (predicted_efficiency < 0.0) {
    return "no predicted efficiency: the first-order value is negative, so the expansion means nothing; the record "
           "is far too short to resolve the OLC weights";
  }
  os << "predicted efficiency E[eff] = " << predicted_efficiency << " is a rough figure: below "
     << kPredictedEfficiencyReliable
     << " the expansion in the error of Q it rests on (the weights' first-order change) misses terms of several "
        "hundredths; the record resolves the OLC weights poorly";
  const double need_s = RecordDurationForEfficiency(record_duration_s, predicted_efficiency, 0.95);
  if (need_s > 0.0) os << "; E[eff] = 0.95 needs about " << need_s << " s of record (`vgyro plan`)";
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
  // eff = 1 / (1 + x), E[x] ~ 1/duration: invert at the mean, E[eff] ~ 1 / (1 + E[x]).
  if (!(target_efficiency > 0.0 && target_efficiency < 1.0) || !(duration_s > 0.0)) return 0.0;
  if (!(predicted_efficiency < 1.0)) return duration_s;  // already at (or numerically above) the limit
  if (!(predicted_efficiency > 0.0)) return 0.0;
  const double loss = 1.0 / predicted_efficiency - 1.0, want = 1.0 / target_efficiency - 1.0;
  return duration_s * loss / want;
}

}  // namespace vgyro
