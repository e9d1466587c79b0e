// Anderson acceleration of the reweighting (anderson_mixing.h).

#include "anderson_mixing.h"

#include <cmath>

#include <Eigen/QR>

namespace vgyro::joint_internal {

namespace {

// Beyond this |gamma|_inf the extrapolation is dominated by differences of nearly equal steps.
constexpr double kMaxMixingCoefficient = 1e3;

}  // namespace

Eigen::VectorXd AndersonMixing::Propose(const Eigen::VectorXd& x, const Eigen::VectorXd& g, bool* extrapolated) {
  *extrapolated = false;
  if (!x_.empty() && (x_.back().size() != x.size() || !x.allFinite() || !g.allFinite())) Restart();
  if (!x_.empty()) {
    // Restart when the residual grows: the history then describes a different regime.
    const double f_prev = (g_.back() - x_.back()).norm();
    if (!((g - x).norm() < f_prev)) Restart();
  }
  x_.push_back(x);
  g_.push_back(g);
  while (static_cast<int>(x_.size()) > memory_ + 1) {
    x_.pop_front();
    g_.pop_front();
  }
  const int k = static_cast<int>(x_.size()) - 1;
  if (k < 1) return g;
  const Eigen::Index n = x.size();
  Eigen::MatrixXd df(n, k), dg(n, k);
  for (int i = 0; i < k; ++i) {
    df.col(i) = (g_[i + 1] - x_[i + 1]) - (g_[i] - x_[i]);
    dg.col(i) = g_[i + 1] - g_[i];
  }
  const Eigen::VectorXd f = g - x;
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(df);
  qr.setThreshold(1e-10);
  if (qr.rank() == 0) return g;
  const Eigen::VectorXd gamma = qr.solve(f);
  if (!gamma.allFinite() || gamma.lpNorm<Eigen::Infinity>() > kMaxMixingCoefficient) {
    Restart();
    x_.push_back(x);
    g_.push_back(g);
    return g;
  }
  *extrapolated = true;
  return g - dg * gamma;
}

}  // namespace vgyro::joint_internal
