#include "vgyro/filters/static_fuser.h"

#include <algorithm>
#include <utility>
#include <cmath>
#include <numeric>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "vgyro/filters/target_tau_weights.h"
#include "vgyro/models/min_drift_weights.h"

namespace vgyro {
namespace {

std::string FormatDouble(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

// c = M^-1 1 / (1'M^-1 1): the library's one implementation and singularity rule (refuses a singular or
// indefinite M), with the fuser's remedies named in its messages.
StatusOr<Eigen::VectorXd> MinimumDriftWeightsOrHint(const Eigen::MatrixXd& M, const char* what) {
  MinimumDriftOptions options;
  options.what = what;
  options.hint = " (use olc-pinv or olc-reg, or a PSD-constrained fit)";
  VGYRO_ASSIGN_OR_RETURN(MinimumDrift md, MinimumDriftWeights(M, options));
  return std::move(md.weights);
}

}  // namespace

StatusOr<Eigen::VectorXd> StaticCombinerWeights(FuserKind kind, const Eigen::MatrixXd& Q, const FuserOptions& options) {
  const Eigen::Index g = Q.rows();
  if (g < 1 || Q.cols() != g) return InvalidArgumentError("Q must be square and non-empty");
  if (!Q.allFinite()) return InvalidArgumentError("Q has non-finite entries");
  switch (kind) {
    case FuserKind::kAverage:
      return Eigen::VectorXd(Eigen::VectorXd::Constant(g, 1.0 / static_cast<double>(g)));
    case FuserKind::kDiagonal: {
      const Eigen::VectorXd q = Q.diagonal();
      if (!(q.minCoeff() > 0)) {
        return FailedPreconditionError("diagonal weights need every Q_ii > 0 (smallest is " +
                                       FormatDouble(q.minCoeff()) + ")");
      }
      const Eigen::VectorXd w = q.cwiseInverse();
      return Eigen::VectorXd(w / w.sum());
    }
    case FuserKind::kOlc:
      return MinimumDriftWeightsOrHint(Q, "Q");
    case FuserKind::kOlcTau:
      return MinimumDriftWeightsOrHint(Q, "A(tau)");
    case FuserKind::kOlcRegularized: {
      const double scale = options.regularization * Q.trace() / static_cast<double>(g);
      Eigen::MatrixXd Ql = Q;
      Ql.diagonal().array() += scale;
      return MinimumDriftWeightsOrHint(Ql, "Q + lambda tr(Q)/g I");
    }
    case FuserKind::kOlcPinv: {
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Q);
      if (es.info() != Eigen::Success) return FailedPreconditionError("eigen-decomposition of Q failed");
      const Eigen::VectorXd& lam = es.eigenvalues();
      std::vector<Eigen::Index> order(static_cast<size_t>(g));
      std::iota(order.begin(), order.end(), Eigen::Index{0});
      std::sort(order.begin(), order.end(),
                [&](Eigen::Index a, Eigen::Index b) { return std::abs(lam(a)) < std::abs(lam(b)); });
      const Eigen::Index drop = std::min<Eigen::Index>(options.pinv_drop, g - 1);
      const double lmax = std::abs(lam(order.back()));
      Eigen::VectorXd x = Eigen::VectorXd::Zero(g);
      const Eigen::VectorXd ones = Eigen::VectorXd::Ones(g);
      for (Eigen::Index j = drop; j < g; ++j) {
        const Eigen::Index k = order[static_cast<size_t>(j)];
        if (!(std::abs(lam(k)) > 1e-14 * lmax)) {
          return FailedPreconditionError("Q keeps a zero singular value after dropping " + std::to_string(drop) +
                                         " (drop more)");
        }
        x += es.eigenvectors().col(k) * (es.eigenvectors().col(k).dot(ones) / lam(k));
      }
      const double s = x.sum();
      if (!(s > 0) || !std::isfinite(s)) {
        return FailedPreconditionError("truncated pseudo-inverse gives 1'Q^+ 1 = " + FormatDouble(s) + " <= 0");
      }
      return Eigen::VectorXd(x / s);
    }
    case FuserKind::kKalman:
      break;
  }
  return InvalidArgumentError(std::string(FuserKindName(kind)) + " is not a static combiner");
}

StatusOr<std::unique_ptr<StaticFuser>> StaticFuser::Create(const FuserOptions& options, const ArrayNoiseModel& model) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (options.kind == FuserKind::kKalman) return InvalidArgumentError("kalman is not a static combiner");
  if (model.num_gyros() < 1 || model.num_gyros() > kMaxFuserGyros) {
    return InvalidArgumentError("a fuser takes 1 to " + std::to_string(kMaxFuserGyros) + " gyros, model has " +
                                std::to_string(model.num_gyros()));
  }
  Eigen::MatrixXd allan_cov;
  if (options.kind == FuserKind::kOlcTau) {
    if (!(options.target_tau_s > 0.0)) return InvalidArgumentError("olc-tau needs target_tau_s > 0 (the design averaging time, s)");
    VGYRO_ASSIGN_OR_RETURN(allan_cov, TargetTauAllanCovariance(model, options.target_tau_s));
  }
  // The full set must work: a model that cannot support the rule is an error, not a silent fallback.
  VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd c, StaticCombinerWeights(options.kind, options.kind == FuserKind::kOlcTau
                                                                                    ? allan_cov
                                                                                    : model.Q_rad2_per_s3(),
                                                                  options));
  std::unique_ptr<StaticFuser> f(new StaticFuser(options, model));
  f->allan_cov_ = std::move(allan_cov);
  f->full_ = f->MakeCombination(FullGyroMask(model.num_gyros()));
  f->weights_ = c;
  f->predicted_.arw_psd_rad2_per_s = f->full_.arw_psd;
  f->predicted_.rrw_psd_rad2_per_s3 = f->full_.drift_psd;
  return f;
}

StaticFuser::Combination StaticFuser::MakeCombination(std::uint64_t mask) const {
  const int g = num_gyros();
  Combination comb;
  comb.mask = mask;
  for (int i = 0; i < g; ++i) {
    if (mask & (std::uint64_t{1} << i)) comb.gyros.push_back(i);
  }
  const Eigen::Index s = static_cast<Eigen::Index>(comb.gyros.size());
  const bool tau_rule = options_.kind == FuserKind::kOlcTau;
  Eigen::MatrixXd Qs(s, s), Rs(s, s), As(tau_rule ? s : 0, tau_rule ? s : 0);
  const Eigen::MatrixXd& Q = model_.Q_rad2_per_s3();
  const Eigen::MatrixXd& R = model_.R_rad2_per_s();
  for (Eigen::Index a = 0; a < s; ++a) {
    for (Eigen::Index b = 0; b < s; ++b) {
      const Eigen::Index i = comb.gyros[static_cast<size_t>(a)], j = comb.gyros[static_cast<size_t>(b)];
      Qs(a, b) = Q(i, j);
      Rs(a, b) = R(i, j);
      if (tau_rule) As(a, b) = allan_cov_(i, j);
    }
  }
  auto c = StaticCombinerWeights(options_.kind, tau_rule ? As : Qs, options_);
  const bool full = mask == FullGyroMask(g);
  if (c.ok()) {
    comb.c = *c;
    comb.status = full ? FuseStatus::kAllGyros : FuseStatus::kSubset;
  } else {
    comb.c = Eigen::VectorXd::Constant(s, 1.0 / static_cast<double>(s));
    comb.status = FuseStatus::kFallback;
  }
  const double T = model_.sample_period_s();
  const double pb0 = options_.initial_bias_std_rad_s * options_.initial_bias_std_rad_s;
  comb.arw_psd = comb.c.dot(Rs * comb.c);
  comb.drift_psd = comb.c.dot(Qs * comb.c);
  comb.white_var = comb.arw_psd / T + pb0 * comb.c.squaredNorm();
  return comb;
}

const StaticFuser::Combination& StaticFuser::Lookup(std::uint64_t mask) {
  if (mask == full_.mask) return full_;
  auto it = cache_.find(mask);
  if (it != cache_.end()) return it->second;
  if (static_cast<int>(cache_.size()) >= options_.max_cached_subsets) cache_.clear();
  return cache_.emplace(mask, MakeCombination(mask)).first->second;
}

StatusOr<Eigen::VectorXd> StaticFuser::SubsetWeights(std::uint64_t mask) {
  if (mask == 0 || (mask & ~FullGyroMask(num_gyros())) != 0) return InvalidArgumentError("bad gyro subset mask");
  const Combination& comb = Lookup(mask);
  if (comb.status == FuseStatus::kFallback) {
    VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd unused, StaticCombinerWeights(options_.kind,
                                                                         Eigen::MatrixXd::Identity(1, 1), options_));
    (void)unused;
    return FailedPreconditionError(std::string(FuserKindName(options_.kind)) +
                                   ": the rule is undefined for this subset (singular or indefinite Q_SS)");
  }
  Eigen::VectorXd c = Eigen::VectorXd::Zero(num_gyros());
  for (size_t a = 0; a < comb.gyros.size(); ++a) c(comb.gyros[a]) = comb.c(static_cast<Eigen::Index>(a));
  return c;
}

StatusOr<PredictedNoise> StaticFuser::DoPredictedForSubset(std::uint64_t mask) {
  const Combination& comb = Lookup(mask);
  if (comb.status == FuseStatus::kFallback) {
    return FailedPreconditionError(std::string(FuserKindName(options_.kind)) +
                                   ": the rule is undefined for this subset (singular or indefinite Q_SS)");
  }
  PredictedNoise p;
  p.arw_psd_rad2_per_s = comb.arw_psd;
  p.rrw_psd_rad2_per_s3 = comb.drift_psd;
  return p;
}

std::string StaticFuser::Describe() const {
  std::ostringstream os;
  os << name_;
  if (options_.kind == FuserKind::kOlcPinv) os << " (Eq. 54, " << options_.pinv_drop << " singular values dropped)";
  if (options_.kind == FuserKind::kOlcRegularized) os << " (lambda = " << options_.regularization << ")";
  if (options_.kind == FuserKind::kOlcTau) os << " (minimum Allan variance at tau = " << options_.target_tau_s << " s)";
  return os.str();
}

void StaticFuser::DoReset() { started_ = false; }

FuseResult StaticFuser::DoUpdate(double t_s, const double* rates, std::uint64_t mask) {
  if (!started_) {
    started_ = true;
    t0_s_ = t_s;
  }
  FuseResult r;
  if (mask == 0) return r;  // NaN, kNoGyros
  const Combination& comb = Lookup(mask);
  double acc = 0.0;
  for (size_t a = 0; a < comb.gyros.size(); ++a) acc += comb.c(static_cast<Eigen::Index>(a)) * rates[comb.gyros[a]];
  r.rate_rad_s = acc;
  r.variance_rad2_per_s2 = comb.white_var + comb.drift_psd * (t_s - t0_s_);
  r.gyros_used_mask = mask;
  r.gyros_used = static_cast<int>(comb.gyros.size());
  r.status = comb.status;
  return r;
}

void StaticFuser::DoUpdateBatch(const TimeAxis& time, const Eigen::Ref<const Eigen::MatrixXd>& rates, bool all_finite,
                                FuseBatch* out) {
  const Eigen::Index n = rates.cols();
  if (!started_) {
    started_ = true;
    t0_s_ = time.At(0);
  }
  // One GEMV over the block, c' times the g x N matrix; epochs with missing gyros are redone below.
  out->rate_rad_s.noalias() = rates.transpose() * full_.c;
  if (time.t != nullptr) {
    const Eigen::Map<const Eigen::VectorXd> t(time.t, n);
    out->variance_rad2_per_s2 = ((t.array() - t0_s_) * full_.drift_psd + full_.white_var).matrix();
  } else {
    const double base = full_.white_var + full_.drift_psd * (time.t0 - t0_s_);
    const double step = full_.drift_psd * time.dt;
    for (Eigen::Index k = 0; k < n; ++k) out->variance_rad2_per_s2(k) = base + step * static_cast<double>(k);
  }
  std::fill(out->gyros_used_mask.begin(), out->gyros_used_mask.end(), full_.mask);
  std::fill(out->status.begin(), out->status.end(), FuseStatus::kAllGyros);
  if (all_finite) return;
  const int g = num_gyros();
  for (Eigen::Index k = 0; k < n; ++k) {
    const double* col = rates.data() + k * rates.outerStride();
    const std::uint64_t mask = FiniteMask(col, g);
    if (mask == full_.mask) continue;
    const FuseResult r = DoUpdate(time.At(k), col, mask);
    out->rate_rad_s(k) = r.rate_rad_s;
    out->variance_rad2_per_s2(k) = r.variance_rad2_per_s2;
    out->gyros_used_mask[static_cast<size_t>(k)] = r.gyros_used_mask;
    out->status[static_cast<size_t>(k)] = r.status;
  }
}

}  // namespace vgyro
