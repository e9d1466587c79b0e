// The joint fit's initial point (fit_joint_internal.h): the paper fit projected onto the PSD cone,
// the scales that normalize the parameters, and theta (Cholesky factors) there.
#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>

#include "fit_joint_internal.h"

namespace vgyro::joint_internal {

StatusOr<InitialPoint> MakeInitialPoint(const AllanCovarianceSet& set, const JointFitOptions& options,
                                        const PaperFitResult& pf) {
  const int g = set.num_gyros();
  InitialPoint ip;
  ModelState& st = ip.st;
  Scales& sc = ip.sc;
  Theta& th = ip.th;
  // Initial point: the paper fit projected onto the PSD cone.
  st.r_d = Eigen::MatrixXd::Zero(g, g);
  for (int i = 0; i < g; ++i) {
    double r = pf.r_d(i, i);
    if (!(r > 0.0)) r = set.ac.front()(i, i) * static_cast<double>(set.m.front());  // AV ~ R/m at the shortest scale
    st.r_d(i, i) = std::max(r, 1e-300);
  }
  sc.r = st.r_d.diagonal().mean();
  if (options.full_r) {
    Eigen::MatrixXd r0 = st.r_d;
    const double m1 = static_cast<double>(set.m.front());
    for (int i = 0; i < g; ++i) {
      for (int j = 0; j < g; ++j) {
        if (i != j) r0(i, j) = m1 * set.ac.front()(i, j);
      }
    }
    st.r_d = ClipEigenvalues(r0, options.psd_floor_fraction * sc.r);
  }
  {
    Eigen::MatrixXd q0 = 0.5 * (pf.q_d + pf.q_d.transpose());
    double qscale = 0.0;
    for (int i = 0; i < g; ++i) qscale += std::max(q0(i, i), 0.0);
    qscale /= g;
    if (!(qscale > 0.0)) {
      for (int i = 0; i < g; ++i) qscale += pf.gyros[i].q_d_upper_bound;
      qscale = std::max(0.1 * qscale / g, 1e-300);
    }
    for (int i = 0; i < g; ++i) {
      if (!(q0(i, i) > 0.0)) q0(i, i) = std::max(pf.gyros[i].q_d_upper_bound * 0.1, qscale * 1e-3);
    }
    st.q_d = ClipEigenvalues(q0, options.psd_floor_fraction * qscale);
    sc.q = st.q_d.diagonal().mean();
  }
  {
    // Scales of the extra terms: quantization comparable to R at m = 1, bias instability and
    // Gauss-Markov to the AV minimum, the ramp to the AV minimum at the longest scale.
    sc.e[0] = sc.r;
    double av_min = 0.0;
    for (int i = 0; i < g; ++i) {
      double mn = set.ac.front()(i, i);
      for (const auto& a : set.ac) mn = std::min(mn, a(i, i));
      av_min += std::max(mn, 0.0);
    }
    sc.e[1] = sc.e[2] = std::max(av_min / g, 1e-300 * sc.r);
    const double mk = static_cast<double>(set.m.back());
    sc.e[3] = std::max(sc.e[1] / (mk * mk), 1e-300 * sc.r);
  }

  {
    Eigen::LLT<Eigen::MatrixXd> lq(st.q_d / sc.q);
    if (lq.info() != Eigen::Success) return InternalError("initial Q is not positive definite after projection");
    th.lq = MatrixToTri(lq.matrixL());
    if (options.full_r) {
      Eigen::LLT<Eigen::MatrixXd> lr(st.r_d / sc.r);
      if (lr.info() != Eigen::Success) return InternalError("initial R is not positive definite after projection");
      th.r = MatrixToTri(lr.matrixL());
    } else {
      for (int i = 0; i < g; ++i) th.r.push_back(std::log(st.r_d(i, i) / sc.r));
    }
  }

  return ip;
}

}  // namespace vgyro::joint_internal
