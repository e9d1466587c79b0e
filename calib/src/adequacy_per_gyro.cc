// AssessAdequacyPerGyro (vgyro/calib/adequacy.h): each gyro's Allan variances alone, Bonferroni over gyros.
#include <algorithm>
#include <numeric>
#include <sstream>

#include "fit_internal.h"
#include "vgyro/calib/adequacy.h"
#include "vgyro/core/gyro_names.h"

namespace vgyro {
namespace {

// Gyro i of `set` as a 1-gyro set (its Allan variances; the same scales, counts and segments).
AllanCovarianceSet OneGyro(const AllanCovarianceSet& set, int i) {
  AllanCovarianceSet s;
  s.estimator = set.estimator;
  s.sample_period_s = set.sample_period_s;
  s.num_samples = set.num_samples;
  s.gyro_names = {GyroNameOr(set.gyro_names, i)};
  s.m = set.m;
  s.count = set.count;
  s.segment_lengths = set.segment_lengths;
  s.ac.reserve(set.ac.size());
  for (const Eigen::MatrixXd& a : set.ac) s.ac.push_back(Eigen::MatrixXd::Constant(1, 1, a(i, i)));
  return s;
}

}  // namespace

StatusOr<AdequacyResult> AssessAdequacyPerGyro(const AllanCovarianceSet& set, const Eigen::MatrixXd& r_d,
                                               const Eigen::MatrixXd& q_d, int params_per_gyro,
                                               const AdequacyOptions& options) {
  return calib_internal::AssessAdequacyPerGyroWithKernels(set, nullptr, r_d, q_d, params_per_gyro, options);
}

StatusOr<AdequacyResult> calib_internal::AssessAdequacyPerGyroWithKernels(
    const AllanCovarianceSet& set, const KernelMatrices* kernels, const Eigen::MatrixXd& r_d, const Eigen::MatrixXd& q_d,
    int params_per_gyro, const AdequacyOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const int g = set.num_gyros();
  if (g == 0 || set.num_scales() == 0) return InvalidArgumentError("adequacy: empty Allan set");
  if (r_d.rows() != g || r_d.cols() != g || q_d.rows() != g || q_d.cols() != g) {
    return InvalidArgumentError("adequacy: the model's matrices do not match the set's " + std::to_string(g) + " gyros");
  }
  if (params_per_gyro < 0) return InvalidArgumentError("adequacy: params_per_gyro must be >= 0");
  AdequacyOptions one = options;
  one.significance = options.significance / g;
  one.term_replicates = 0;
  AdequacyResult out;
  out.significance = options.significance;
  const Eigen::Index K = static_cast<Eigen::Index>(set.num_scales());
  out.z = Eigen::MatrixXd::Zero(g, K);
  out.gyro_mean_z2 = Eigen::VectorXd::Zero(g);
  out.scale_mean_z2 = Eigen::VectorXd::Zero(K);
  std::vector<double> p(static_cast<size_t>(g), 1.0);
  // The kernels depend on the estimator, N, the scales and the segments only: the same for every gyro.
  calib_internal::KernelMatrices km;
  for (int i = 0; i < g; ++i) {
    const AllanCovarianceSet si = OneGyro(set, i);
    VGYRO_RETURN_IF_ERROR(calib_internal::CheckSet(si, 1).WithPrefix("gyro " + si.gyro_names[0] + ": "));
    if (i == 0 && kernels == nullptr) km = calib_internal::MakeKernelMatrices(si, /*paper_closed_form=*/false);
    auto r = calib_internal::AssessAdequacyWithKernels(si, kernels != nullptr ? *kernels : km, r_d.block(i, i, 1, 1),
                                                       q_d.block(i, i, 1, 1), {}, params_per_gyro, one);
    if (!r.ok()) return r.status().WithPrefix("gyro " + si.gyro_names[0] + ": ");
    if (i == 0) out.tau_s = r->tau_s;
    out.pairs.emplace_back(i, i);
    if (r->z.cols() == K) out.z.row(i) = r->z.row(0);
    out.gyro_mean_z2(i) = r->gyro_mean_z2(0);
    out.chi2 += r->chi2;
    out.chi2_uncalibrated += r->chi2_uncalibrated;
    out.num_entries += r->num_entries;
    out.num_parameters += r->num_parameters;
    out.dof += r->dof;
    p[static_cast<size_t>(i)] = r->p_value;
    out.adequate = out.adequate && r->adequate;
    out.q_d_longest_tau_bound.push_back(r->q_d_longest_tau_bound[0]);
    out.rrw_exceeds_bound.push_back(r->rrw_exceeds_bound[0]);
    out.q_d_simultaneous_bound.push_back(r->q_d_simultaneous_bound[0]);
    if (i == 0) out.covariance = r->covariance;
  }
  out.scale_mean_z2 = out.z.array().square().colwise().mean().transpose();
  out.p_value = std::min(1.0, g * *std::min_element(p.begin(), p.end()));
  out.se_inflation = out.adequate ? 1.0 : std::sqrt(std::max(1.0, out.chi2 / std::max(1, out.dof)));
  std::vector<int> gi(static_cast<size_t>(g));
  std::iota(gi.begin(), gi.end(), 0);
  std::stable_sort(gi.begin(), gi.end(), [&](int a, int b) { return p[static_cast<size_t>(a)] < p[static_cast<size_t>(b)]; });
  gi.resize(static_cast<size_t>(std::min(g, options.worst_count)));
  out.worst_gyros = gi;
  std::vector<int> ki(static_cast<size_t>(K));
  std::iota(ki.begin(), ki.end(), 0);
  std::stable_sort(ki.begin(), ki.end(), [&](int a, int b) { return out.scale_mean_z2(a) > out.scale_mean_z2(b); });
  ki.resize(static_cast<size_t>(std::min<Eigen::Index>(K, options.worst_count)));
  out.worst_scales = ki;
  std::ostringstream os;
  os << "per gyro (its Allan variances alone; cross-gyro correlations not used): " << out.covariance
     << "; verdict by Bonferroni over the " << g << " gyros (misfit when a gyro's p < " << options.significance << " / "
     << g << "), p = min(1, g min p_i), chi2 and dof summed over gyros";
  out.covariance = os.str();
  return out;
}

}  // namespace vgyro
