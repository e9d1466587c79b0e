#include "vgyro/models/array_noise_model.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/models/min_drift_weights.h"

#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace vgyro {
namespace {

Status CheckMatrix(const Eigen::MatrixXd& M, const char* name, Eigen::Index g) {
  if (M.rows() != g || M.cols() != g) {
    std::ostringstream os;
    os << name << " is " << M.rows() << " x " << M.cols() << ", expected " << g << " x " << g;
    return InvalidArgumentError(os.str());
  }
  if (!M.allFinite()) return InvalidArgumentError(std::string(name) + " has non-finite entries");
  const double scale = std::max(M.cwiseAbs().maxCoeff(), 1e-300);
  for (Eigen::Index i = 0; i < g; ++i) {
    for (Eigen::Index j = i + 1; j < g; ++j) {
      if (std::abs(M(i, j) - M(j, i)) > 1e-9 * scale) {
        std::ostringstream os;
        os << name << " is not symmetric: [" << i << "][" << j << "] = " << M(i, j) << " but [" << j << "][" << i
           << "] = " << M(j, i);
        return InvalidArgumentError(os.str());
      }
    }
  }
  return OkStatus();
}

bool IsPsd(const Eigen::MatrixXd& M, double* min_eig) {
  if (M.rows() == 0) return true;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(M, Eigen::EigenvaluesOnly);
  const double lo = es.eigenvalues()(0);
  const double hi = es.eigenvalues().cwiseAbs().maxCoeff();
  *min_eig = lo;
  return lo >= -1e-12 * hi;
}

}  // namespace

StatusOr<ArrayNoiseModel> ArrayNoiseModel::Make(double T, const Eigen::MatrixXd& R, const Eigen::MatrixXd& Q,
                                                std::vector<std::string> names, bool require_psd) {
  if (!(T > 0.0) || !std::isfinite(T)) {
    return InvalidArgumentError("sample period must be finite and > 0, got " + std::to_string(T) + " s");
  }
  const Eigen::Index g = R.rows();
  if (g == 0) return InvalidArgumentError("model has no gyros");
  VGYRO_RETURN_IF_ERROR(CheckMatrix(R, "R_rad2_per_s", g));
  VGYRO_RETURN_IF_ERROR(CheckMatrix(Q, "Q_rad2_per_s3", g));
  if (names.empty()) {
    names = DefaultGyroNames(g);
  }
  if (static_cast<Eigen::Index>(names.size()) != g) {
    return InvalidArgumentError("model has " + std::to_string(g) + " gyros but " + std::to_string(names.size()) +
                                " names");
  }
  ArrayNoiseModel m;
  m.sample_period_s_ = T;
  m.R_ = 0.5 * (R + R.transpose());
  m.Q_ = 0.5 * (Q + Q.transpose());
  m.names_ = std::move(names);
  double min_r = 0, min_q = 0;
  const bool r_psd = IsPsd(m.R_, &min_r);
  const bool q_psd = IsPsd(m.Q_, &min_q);
  m.is_psd_ = r_psd && q_psd;
  if (require_psd && !m.is_psd_) {
    std::ostringstream os;
    os << (r_psd ? "Q_rad2_per_s3" : "R_rad2_per_s") << " is not positive semidefinite (smallest eigenvalue "
       << (r_psd ? min_q : min_r) << ")";
    return FailedPreconditionError(os.str());
  }
  return m;
}

StatusOr<ArrayNoiseModel> ArrayNoiseModel::Create(double T, const Eigen::MatrixXd& R, const Eigen::MatrixXd& Q,
                                                  std::vector<std::string> names) {
  return Make(T, R, Q, std::move(names), true);
}

StatusOr<ArrayNoiseModel> ArrayNoiseModel::CreateUnchecked(double T, const Eigen::MatrixXd& R,
                                                           const Eigen::MatrixXd& Q, std::vector<std::string> names) {
  return Make(T, R, Q, std::move(names), false);
}

StatusOr<ArrayNoiseModel> ArrayNoiseModel::FromPerSample(double T, const Eigen::MatrixXd& R_d,
                                                         const Eigen::MatrixXd& Q_d, std::vector<std::string> names) {
  if (!(T > 0.0) || !std::isfinite(T)) {
    return InvalidArgumentError("sample period must be finite and > 0, got " + std::to_string(T) + " s");
  }
  return Make(T, R_d * T, Q_d / T, std::move(names), true);
}

StatusOr<double> InverseOnesQuadratic(const Eigen::MatrixXd& M) {
  MinimumDriftOptions options;
  options.what = "M";
  VGYRO_ASSIGN_OR_RETURN(MinimumDrift md, MinimumDriftWeights(M, options));
  return 1.0 / md.ones_inv_ones;
}

StatusOr<double> ArrayNoiseModel::DriftBound() const { return InverseOnesQuadratic(Q_); }
StatusOr<double> ArrayNoiseModel::ArwBound() const { return InverseOnesQuadratic(R_); }

StatusOr<ArrayNoiseModel> ArrayNoiseModel::Subset(const std::vector<int>& idx) const {
  const int g = num_gyros();
  Eigen::MatrixXd R(idx.size(), idx.size()), Q(idx.size(), idx.size());
  std::vector<std::string> names;
  for (size_t a = 0; a < idx.size(); ++a) {
    if (idx[a] < 0 || idx[a] >= g) return InvalidArgumentError("gyro index " + std::to_string(idx[a]) + " out of range");
    names.push_back(names_[static_cast<size_t>(idx[a])]);
    for (size_t b = 0; b < idx.size(); ++b) {
      R(a, b) = R_(idx[a], idx[b]);
      Q(a, b) = Q_(idx[a], idx[b]);
    }
  }
  VGYRO_ASSIGN_OR_RETURN(ArrayNoiseModel m, Make(sample_period_s_, R, Q, std::move(names), false));
  if (!terms_.empty()) {
    std::vector<ExtraNoiseTerms> t;
    for (int i : idx) t.push_back(terms_[static_cast<size_t>(i)]);
    m.terms_ = std::move(t);
  }
  return m;
}

ArrayNoiseModel ReferenceSixGyroModel() {
  const double r[6] = {1.01, 0.712, 0.49, 0.383, 0.385, 0.914};
  Eigen::MatrixXd qm(6, 6);
  qm << 1.19, -0.04, 0.48, -0.76, -1.12, -0.26,   //
      -0.04, 2.20, 0.93, 0.05, 0.15, 0.97,        //
      0.48, 0.93, 16.28, -5.98, 0.26, -1.41,      //
      -0.76, 0.05, -5.98, 9.76, 1.91, 2.54,       //
      -1.12, 0.15, 0.26, 1.91, 2.59, 1.14,        //
      -0.26, 0.97, -1.41, 2.54, 1.14, 11.67;
  Eigen::MatrixXd R_d = Eigen::MatrixXd::Zero(6, 6);
  for (int i = 0; i < 6; ++i) R_d(i, i) = r[i] * 1e-3 / 3600.0;
  const Eigen::MatrixXd Q_d = qm * (1e-3 / (3600.0 * 3600.0 * 3600.0));
  auto m = ArrayNoiseModel::FromPerSample(1.0, R_d, Q_d);
  VGYRO_DCHECK(m.ok());
  return *m;
}

}  // namespace vgyro
