#include "vgyro/filters/kalman_allan.h"

#include <cmath>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "vgyro/filters/kalman_fuser.h"

namespace vgyro {
namespace {

// Sums over one finite filter f (support 0..n-1, sum 0) against the geometric modes p_i (p = 1 - d).
struct FilterSums {
  Eigen::MatrixXd S;   // S_ij = sum_n g_i(n) g_j(n), g_i = f * p_i^n (causal)
  Eigen::VectorXd C;   // C_i = sum_n F_n g_i(n), F = cumsum f
  double FF = 0.0;     // sum_n F_n^2
};

// S_ij = (r(0) + P(p_i) + P(p_j)) / (1 - p_i p_j) with r the autocorrelation of f and
// P(p) = sum_{delta >= 1} r(delta) p^delta = sum_l f_l A_l, A_l = p (A_{l-1} + f_{l-1}) (no r needed).
FilterSums Sums(const std::vector<double>& f, const Eigen::VectorXd& d) {
  const Eigen::Index k = d.size();
  const size_t n = f.size();
  FilterSums out;
  double r0 = 0.0;
  for (double v : f) r0 += v * v;
  Eigen::VectorXd P(k);
  out.C.resize(k);
  for (Eigen::Index i = 0; i < k; ++i) {
    const double p = 1.0 - d(i);
    double A = 0.0, sum = 0.0, gi = 0.0, F = 0.0, c = 0.0;
    for (size_t l = 0; l < n; ++l) {
      if (l > 0) A = p * (A + f[l - 1]);
      sum += f[l] * A;
      gi = p * gi + f[l];
      F += f[l];
      c += F * gi;
    }
    P(i) = sum;
    out.C(i) = c;   // F is 0 from n - 1 on (sum f = 0), so the tail adds nothing
  }
  double F = 0.0;
  for (double v : f) {
    F += v;
    out.FF += F * F;
  }
  out.S.resize(k, k);
  for (Eigen::Index i = 0; i < k; ++i) {
    for (Eigen::Index j = 0; j < k; ++j) {
      const double one_minus_pp = d(i) + d(j) - d(i) * d(j);   // 1 - p_i p_j without cancellation
      out.S(i, j) = (r0 + P(i) + P(j)) / one_minus_pp;
    }
  }
  return out;
}

// sum_n phi_n Qc phi_n', phi_n = gc' F_n - sum_i at_i bc_i' g_i(n) (bc: k x c, gc: c, Qc: c x c).
double RandomWalkSum(const FilterSums& fs, const Eigen::VectorXd& at, const Eigen::MatrixXd& bc,
                     const Eigen::VectorXd& gc, const Eigen::MatrixXd& Qc) {
  const double direct = gc.dot(Qc * gc) * fs.FF;
  const Eigen::VectorXd bq = bc * (Qc * gc);                   // bc_i' Qc gc
  const double cross = (at.array() * bq.array() * fs.C.array()).sum();
  const Eigen::MatrixXd B = bc * Qc * bc.transpose();
  const double modal = (at.asDiagonal() * B * at.asDiagonal()).cwiseProduct(fs.S).sum();
  return direct - 2.0 * cross + modal;
}

}  // namespace

StatusOr<std::vector<double>> KalmanPredictedAllanVariance(const ArrayNoiseModel& model, double q_w,
                                                           const std::vector<int>& gyros,
                                                           const std::vector<std::int64_t>& m,
                                                           const KalmanAllanOptions& options) {
  if (!(options.true_rate_q_w_rad2_per_s3 >= 0) || !std::isfinite(options.true_rate_q_w_rad2_per_s3)) {
    return InvalidArgumentError("kalman Allan variance: true_rate_q_w must be finite and >= 0");
  }
  for (std::int64_t mm : m) {
    if (mm < 1 || mm > (std::int64_t{1} << 31)) {
      return InvalidArgumentError("kalman Allan variance: cluster sizes must be in [1, 2^31], got " + std::to_string(mm));
    }
  }
  VGYRO_ASSIGN_OR_RETURN(const KalmanSteadyState ss, SolveKalmanSteadyState(model, q_w, gyros));
  const double T = model.sample_period_s();
  const Eigen::Index s = static_cast<Eigen::Index>(gyros.size());
  Eigen::MatrixXd R_d(s, s), Q_d(s, s);
  for (Eigen::Index a = 0; a < s; ++a) {
    for (Eigen::Index b = 0; b < s; ++b) {
      R_d(a, b) = model.R_rad2_per_s()(gyros[a], gyros[b]) / T;
      Q_d(a, b) = model.Q_rad2_per_s3()(gyros[a], gyros[b]) * T;
    }
  }
  // The modes of K_z, as in SolveKalmanSteadyState: R_d = L L', L^-1 Qz L^-T = U diag(q) U'.
  const Eigen::LLT<Eigen::MatrixXd> llt(R_d);
  if (llt.info() != Eigen::Success) return FailedPreconditionError("kalman: R of the measured gyros is not positive definite");
  const Eigen::MatrixXd L = llt.matrixL();
  const Eigen::MatrixXd Qz = Eigen::MatrixXd::Constant(s, s, q_w * T) + Q_d;
  Eigen::MatrixXd Qw = L.triangularView<Eigen::Lower>().solve(
      L.triangularView<Eigen::Lower>().solve(Qz).transpose());
  Qw = 0.5 * (Qw + Qw.transpose()).eval();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Qw);
  if (es.info() != Eigen::Success) return FailedPreconditionError("kalman: eigen-decomposition failed");
  const Eigen::ArrayXd q = es.eigenvalues().cwiseMax(0.0).array();
  const Eigen::ArrayXd x = (q + (q.square() + 4.0 * q).sqrt()) / 2.0;
  const Eigen::VectorXd d = (x / (1.0 + x)).matrix();
  if (!(d.minCoeff() > 0.0)) return FailedPreconditionError("kalman Allan variance: a filter mode does not decay");
  const Eigen::MatrixXd& U = es.eigenvectors();
  const Eigen::VectorXd& gamma = ss.dc_weights;
  const Eigen::VectorXd a = (gamma.transpose() * L * U).transpose();            // a_i
  const Eigen::MatrixXd beta = L.triangularView<Eigen::Lower>().solve(U).transpose();  // row i: (U' L^-1)_i
  const Eigen::VectorXd alpha = a.cwiseProduct(d);                               // white-noise mode weights
  const Eigen::VectorXd alpha_rw = a.cwiseProduct((Eigen::VectorXd::Ones(s) - d));  // a_i p_i (random walk)
  const bool interval = options.sampling == RandomWalkSampling::kIntervalAverage;
  const Eigen::MatrixXd R_eff = interval ? Eigen::MatrixXd(R_d + Q_d / 12.0) : R_d;
  const Eigen::MatrixXd Wm = beta * R_eff * beta.transpose();
  // The true rate's random walk enters all gyros (column 1) and leaves through -1 directly.
  const Eigen::MatrixXd beta_w = beta * Eigen::VectorXd::Ones(s);
  const Eigen::VectorXd gamma_w = Eigen::VectorXd::Constant(1, gamma.sum() - 1.0);
  const Eigen::MatrixXd Qw_rate = Eigen::MatrixXd::Constant(1, 1, options.true_rate_q_w_rad2_per_s3 * T);

  std::vector<double> out;
  out.reserve(m.size());
  for (std::int64_t mm : m) {
    const size_t M = static_cast<size_t>(mm);
    std::vector<double> f(2 * M);
    for (size_t l = 0; l < 2 * M; ++l) f[l] = (l < M ? 1.0 : -1.0) / static_cast<double>(mm);
    const FilterSums fw = Sums(f, d);
    const double white = (alpha.asDiagonal() * Wm * alpha.asDiagonal()).cwiseProduct(fw.S).sum();
    double rw;
    if (interval) {
      std::vector<double> fi(2 * M + 1, 0.0);
      for (size_t l = 0; l < 2 * M; ++l) {
        fi[l] += 0.5 * f[l];
        fi[l + 1] += 0.5 * f[l];
      }
      rw = RandomWalkSum(Sums(fi, d), alpha_rw, beta, gamma, Q_d);
    } else {
      rw = RandomWalkSum(fw, alpha_rw, beta, gamma, Q_d);
    }
    double rate = 0.0;
    if (options.true_rate_q_w_rad2_per_s3 > 0) rate = RandomWalkSum(fw, alpha_rw, beta_w, gamma_w, Qw_rate);
    out.push_back(0.5 * (white + rw + rate));
  }
  return out;
}

}  // namespace vgyro
