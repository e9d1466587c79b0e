// Standard errors of the joint fit (fit_joint_internal.h): the covariance of phi from ceres::Covariance
// on theta propagated by the delta method through the map (or the linear GLS covariance H^-1 where it
// is exact or the map is singular), the OLC drift and its SE, and the identifiability of each gyro's Q.

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/SVD>

#include "fit_joint_internal.h"

namespace vgyro::joint_internal {

// The condition number (smallest / largest singular value) of the map's Jacobian dphi (Map). dphi is
// block diagonal (Q's Cholesky map, R's map, the identity of the extra terms), so its singular values
// are those of the blocks: two (n/2)^3 decompositions instead of one n^3 (a full SVD of dphi was
// 10 % of the g = 24 fit). Falls back to the whole matrix if an entry lies outside the blocks.
double MapConditionNumber(const Eigen::MatrixXd& dphi, const Layout& lay) {
  const int nq = lay.n_q(), nr = lay.n_r(), ne = lay.n_e(), ntq = lay.n_tq();
  Eigen::MatrixXd rest = dphi;
  rest.block(lay.off_q(), 0, nq, ntq).setZero();
  rest.block(0, ntq, nr, nr).setZero();
  if (ne > 0) rest.block(lay.off_e(), ntq + nr, ne, ne).setZero();
  double smin = std::numeric_limits<double>::infinity(), smax = 0.0;
  auto add = [&](const Eigen::MatrixXd& b) {
    if (b.size() == 0) return;
    const Eigen::VectorXd sv = Eigen::BDCSVD<Eigen::MatrixXd>(b).singularValues();
    smin = std::min(smin, sv.minCoeff());
    smax = std::max(smax, sv.maxCoeff());
  };
  if (!rest.isZero(0.0)) {
    add(dphi);
  } else {
    add(dphi.block(lay.off_q(), 0, nq, ntq));
    add(dphi.block(0, ntq, nr, nr));
    if (ne > 0) add(dphi.block(lay.off_e(), ntq + nr, ne, ne));
  }
  return smin / std::max(smax, 1e-300);
}
std::string GyroName(const AllanCovarianceSet& set, int i) {
  return i < static_cast<int>(set.gyro_names.size()) ? set.gyro_names[i] : "g" + std::to_string(i);
}

namespace {

// The standard errors of a factor Q's diagonal entries (docs/calibration.md §2b, "Standard errors").
// The delta method through F F' + diag(D) projects the unstructured GLS covariance H^-1 onto the
// factor model; where D_i is resolved the projected SE of Q_ii equals the unstructured one (the
// diagonal is fitted freely through D_i), but where it is not (D_i below ~2 unstructured SEs, the usual
// case at N = 2^19 on the 8-gyro factor array) the linearization at the estimate fails: the SE of
// Q_ii falls with the estimated D_i (to 0.4x the unstructured SE), so the errors and their SEs are
// correlated (mean z^2 2.3 as fitted). And the lift moves D_i up by a shift the SE does not count
// (mean z +0.3). So SE(Q_ii)^2 is the unstructured GLS variance under the same weights (never below
// the projected one) plus the square of the lift's shift. Only the entry SEs: q_d_cov, the OLC
// drift's SE and the predicted efficiency keep the delta method's covariance.
void FactorDiagonalStandardErrors(const NormalEquations& ne, const Layout& lay, double q_scale, JointFitResult* out) {
  Eigen::MatrixXd q_gls, cov_q;
  GlsQ(ne, lay, q_scale, &q_gls, &cov_q);
  for (int p = 0; p < lay.n_pairs; ++p) {
    const int i = lay.pairs[p].first;
    if (lay.pairs[p].second != i) continue;
    const double se = out->q_d_stderr(i, i), shift = out->q_d(i, i) - out->q_d_fit(i, i);
    out->q_d_stderr(i, i) = std::sqrt(std::max(se * se, cov_q(p, p)) + shift * shift);
  }
}

}  // namespace

Eigen::MatrixXd StandardErrors(const ReweightContext& c, const Layout& lay, Theta* th_io, const NormalEquations& ne,
                               const FitSummary& sum, ceres::Problem* problem_io, JointFitResult* out_io) {
  const JointFitOptions& options = c.options;
  const Scales& sc = c.sc;
  const int g = lay.g;
  const int P = lay.n_pairs;
  Theta& th = *th_io;
  ceres::Problem& problem = *problem_io;
  JointFitResult& out = *out_io;
  // Covariance of phi (physical units): ceres::Covariance on theta, delta method through the map.
  const int n = lay.n_phi();
  Eigen::MatrixXd cov_phi;
  if (options.compute_standard_errors && sum.IsSolutionUsable()) {
    std::vector<const double*> blocks = {th.lq.data(), th.r.data()};
    if (lay.extra()) blocks.push_back(th.e.data());
    NormalEquationCost map(lay, ne.uc, ne.w);
    Eigen::VectorXd phin;
    Eigen::MatrixXd dphi;
    map.Map(blocks.data(), &phin, &dphi);
    // The delta method is exact when the map is invertible at the solution; on the boundary of the
    // PSD cone (a singular Cholesky factor) it would report zero error in the boundary direction, so
    // the linear GLS covariance H^-1 is used there instead (both equal H^-1 in the regular case).
    const double cond = MapConditionNumber(dphi, lay);
    Eigen::MatrixXd cov_n;
    bool have = false;
    if (cond > 1e-6 || lay.factor()) {  // a factor model has no PSD boundary (D > 0)
      // cov_theta = (J'J)^+ with J = Uc dphi, as ceres::Covariance (DENSE_SVD, null_space_rank -1)
      // computes it: eigenvalues of J'J below 1e-14 of the largest are dropped. When none is dropped,
      // dphi (J'J)^-1 dphi' = H^-1 exactly (dphi invertible), and H^-1 from the factor Uc is used
      // directly (more accurate, and no SVD with singular vectors of the n x n Jacobian).
      constexpr double kMinReciprocalCondition = 1e-14;
      const Eigen::MatrixXd J = ne.uc.triangularView<Eigen::Upper>() * dphi;
      const Eigen::VectorXd sv = Eigen::BDCSVD<Eigen::MatrixXd>(J).singularValues();
      const double smax = sv.maxCoeff(), smin = sv.minCoeff();
      // A factor Q has fewer parameters than entries (dphi is not square): always the delta method,
      // cov_phi = dphi (J'J)^+ dphi', the SEs of Q from the Jacobian of F F' + diag(D).
      if (!lay.factor() && smax > 0.0 && smin * smin >= kMinReciprocalCondition * smax * smax) {
        cov_n = ne.h_inverse();
        have = true;
      } else {
        ceres::Covariance::Options co;
        co.algorithm_type = ceres::DENSE_SVD;
        co.null_space_rank = -1;
        co.min_reciprocal_condition_number = kMinReciprocalCondition;
        co.num_threads = 1;
        ceres::Covariance cov(co);
        have = cov.Compute(blocks, &problem);
        if (have) {
          const int nt = lay.n_theta();  // = n unless Q is a factor model
          Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> ct(nt, nt);
          have = cov.GetCovarianceMatrix(blocks, ct.data());
          if (have) cov_n = dphi * Eigen::MatrixXd(ct) * dphi.transpose();
        }
      }
    }
    if (!have) {
      cov_n = ne.h_inverse();
      out.notes.push_back("standard errors from the linearized fit (the solution is on the PSD boundary)");
    }
    Eigen::VectorXd s(n);
    s.head(lay.n_r()).setConstant(sc.r);
    s.segment(lay.off_q(), lay.n_q()).setConstant(sc.q);
    for (size_t f = 0; f < lay.fam.size(); ++f) s.segment(lay.off_e() + static_cast<int>(f) * g, g).setConstant(sc.e[lay.fam[f]]);
    cov_phi = s.asDiagonal() * cov_n * s.asDiagonal();
    out.standard_errors_available = cov_phi.allFinite();
  }
  auto sd = [&](int idx) { return std::sqrt(std::max(0.0, cov_phi(idx, idx))); };
  if (out.standard_errors_available) {
    for (int p = 0; p < P; ++p) {
      const int i = lay.pairs[p].first, j = lay.pairs[p].second;
      out.q_d_stderr(i, j) = out.q_d_stderr(j, i) = sd(lay.off_q() + p);
      if (lay.full_r) out.r_d_stderr(i, j) = out.r_d_stderr(j, i) = sd(p);
    }
    if (!lay.full_r) {
      for (int i = 0; i < g; ++i) out.r_d_stderr(i, i) = sd(i);
    }
    if (lay.factor()) {
      FactorDiagonalStandardErrors(ne, lay, sc.q, &out);
      out.notes.push_back(
          "factor Q: the standard error of each Q_ii is the unstructured GLS one under the same weights, plus the "
          "specific-variance lift's shift (the delta method's is too small where D_i is not resolved; q_d_cov "
          "keeps the delta method's)");
    }
  }
  return cov_phi;
}

void OlcDrift(const Layout& lay, const Eigen::MatrixXd& cov_phi, JointFitResult* out_io) {
  const int g = lay.g;
  const int P = lay.n_pairs;
  JointFitResult& out = *out_io;
  // OLC drift and its standard error: d(1/(1'Q^-1 1))/dQ_kl = c_k c_l (2 c_k c_l for a k < l entry).
  auto c = OlcWeights(out.q_d);
  if (c.ok()) {
    out.olc_drift_d = c->dot(out.q_d * *c);
    if (out.standard_errors_available) {
      Eigen::VectorXd grad(P);
      for (int p = 0; p < P; ++p) {
        const int i = lay.pairs[p].first, j = lay.pairs[p].second;
        grad(p) = (i == j ? 1.0 : 2.0) * (*c)(i) * (*c)(j);
      }
      out.olc_drift_d_stderr =
          std::sqrt(std::max(0.0, grad.dot(cov_phi.block(lay.off_q(), lay.off_q(), P, P) * grad)));
      // GLS covariance of Q in vech order, and the expected efficiency of the weights from it.
      out.q_d_cov.resize(P, P);
      for (int p1 = 0; p1 < P; ++p1) {
        for (int p2 = 0; p2 < P; ++p2) {
          out.q_d_cov(VechIndex(lay.pairs[p1].first, lay.pairs[p1].second, g),
                      VechIndex(lay.pairs[p2].first, lay.pairs[p2].second, g)) =
              cov_phi(lay.off_q() + p1, lay.off_q() + p2);
        }
      }
      auto pe = PredictedDriftEfficiency(out.q_d, out.q_d_cov);
      if (pe.ok()) out.predicted_efficiency = *pe;
      // The drift the weights will have under the true Q (the in-sample c'Q_hat c is biased low).
      auto pd = PredictOlcDrift(out.q_d, out.q_d_cov);
      if (pd.ok()) {
        out.olc_drift_predicted_d = pd->predicted;
        out.olc_drift_predicted_d_stderr = pd->predicted_stderr;
      }
    }
  } else {
    out.notes.push_back("the fitted Q is singular: some combination of the gyros shows no drift within the record");
  }
}

void Identifiability(const AllanCovarianceSet& set, const PaperFitResult& pf, JointFitResult* out_io) {
  const int g = set.num_gyros();
  JointFitResult& out = *out_io;
  auto name = [&](int i) { return GyroName(set, i); };
  // Identifiability per gyro.
  out.q_identified.assign(static_cast<size_t>(g), true);
  out.q_d_upper_bound.assign(static_cast<size_t>(g), 0.0);
  for (int i = 0; i < g; ++i) {
    const bool turns_up = pf.gyros[i].m0 != set.m.back();
    const double se = out.q_d_stderr(i, i);
    const bool significant = out.standard_errors_available ? out.q_d(i, i) > 2.0 * se : pf.gyros[i].q_identified;
    out.q_identified[i] = turns_up && significant;
    out.q_d_upper_bound[i] =
        out.standard_errors_available ? out.q_d(i, i) + 2.0 * se : pf.gyros[i].q_d_upper_bound;
    if (!out.q_identified[i]) {
      std::ostringstream os;
      os.precision(4);
      os << "gyro " << name(i) << ": rate random walk not identified (Allan variance "
         << (turns_up ? "turn-up not significant" : "never turns upward") << "); Q_d <= " << out.q_d_upper_bound[i]
         << " per sample (2 sigma), fitted " << out.q_d(i, i);
      out.notes.push_back(os.str());
    }
  }
}

}  // namespace vgyro::joint_internal
