#include "vgyro/filters/fuser.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <sstream>

#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/filters/static_fuser.h"

namespace vgyro {
namespace {

// rates.allFinite() in one pass that vectorizes: Inf and NaN have every exponent bit set, and only they carry
// into bit 63 when one more unit of the exponent is added (AND, ADD and OR on the bits).
bool AllFiniteRates(const Eigen::Ref<const Eigen::MatrixXd>& rates) {
  constexpr std::uint64_t kExponent = 0x7ff0000000000000ULL, kExponentUnit = 0x0010000000000000ULL;
  std::uint64_t bad = 0;
  const auto scan = [&](const double* p, Eigen::Index n) {
    for (Eigen::Index i = 0; i < n; ++i) {
      std::uint64_t u;
      std::memcpy(&u, p + i, 8);
      bad |= (u & kExponent) + kExponentUnit;
    }
  };
  if (rates.outerStride() == rates.rows()) {
    scan(rates.data(), rates.size());
  } else {
    for (Eigen::Index k = 0; k < rates.cols(); ++k) scan(rates.data() + k * rates.outerStride(), rates.rows());
  }
  return (bad >> 63) == 0;
}

}  // namespace

const char* FuserKindName(FuserKind kind) {
  switch (kind) {
    case FuserKind::kAverage: return "average";
    case FuserKind::kDiagonal: return "diagonal";
    case FuserKind::kOlc: return "olc";
    case FuserKind::kOlcPinv: return "olc-pinv";
    case FuserKind::kOlcRegularized: return "olc-reg";
    case FuserKind::kOlcTau: return "olc-tau";
    case FuserKind::kKalman: return "kalman";
  }
  return "unknown";
}

StatusOr<FuserKind> ParseFuserKind(const std::string& text) {
  for (FuserKind k : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc, FuserKind::kOlcPinv,
                      FuserKind::kOlcRegularized, FuserKind::kOlcTau, FuserKind::kKalman}) {
    if (text == FuserKindName(k)) return k;
  }
  return InvalidArgumentError("unknown fuser '" + text +
                              "' (expected average, diagonal, olc, olc-pinv, olc-reg, olc-tau or kalman)");
}

const char* FuseStatusName(FuseStatus status) {
  switch (status) {
    case FuseStatus::kAllGyros: return "all";
    case FuseStatus::kSubset: return "subset";
    case FuseStatus::kFallback: return "fallback";
    case FuseStatus::kNoGyros: return "none";
  }
  return "unknown";
}

const char* KalmanGaussMarkovName(KalmanGaussMarkov mode) {
  switch (mode) {
    case KalmanGaussMarkov::kStates: return "states";
    case KalmanGaussMarkov::kOff: return "off";
  }
  return "?";
}

StatusOr<KalmanGaussMarkov> ParseKalmanGaussMarkov(const std::string& text) {
  if (text == "states") return KalmanGaussMarkov::kStates;
  if (text == "off") return KalmanGaussMarkov::kOff;
  return InvalidArgumentError("kalman Gauss-Markov mode must be states or off, got '" + text + "'");
}

Status FuserOptions::Validate() const {
  if (pinv_drop < 0) return InvalidArgumentError("pinv_drop must be >= 0, got " + std::to_string(pinv_drop));
  if (!(regularization >= 0) || !std::isfinite(regularization)) {
    return InvalidArgumentError("regularization must be finite and >= 0");
  }
  if (!(target_tau_s >= 0) || !std::isfinite(target_tau_s)) {
    return InvalidArgumentError("target_tau_s must be finite and >= 0 s (0 = unset)");
  }
  if (!(kalman_q_w_rad2_per_s3 >= 0) || !std::isfinite(kalman_q_w_rad2_per_s3)) {
    return InvalidArgumentError("kalman q_w must be finite and >= 0 rad^2/s^3 (0 = default)");
  }
  if (!(initial_rate_std_rad_s >= 0) || !std::isfinite(initial_rate_std_rad_s)) {
    return InvalidArgumentError("initial_rate_std_rad_s must be finite and >= 0 (0 = default)");
  }
  if (!(initial_bias_std_rad_s >= 0) || !std::isfinite(initial_bias_std_rad_s)) {
    return InvalidArgumentError("initial_bias_std_rad_s must be finite and >= 0");
  }
  if (max_cached_subsets < 1) return InvalidArgumentError("max_cached_subsets must be >= 1");
  if (kalman_gauss_markov != KalmanGaussMarkov::kStates && kalman_gauss_markov != KalmanGaussMarkov::kOff) {
    return InvalidArgumentError("kalman_gauss_markov: unknown mode");
  }
  return OkStatus();
}

void FuseBatch::Resize(Eigen::Index n) {
  if (rate_rad_s.size() != n) rate_rad_s.resize(n);
  if (variance_rad2_per_s2.size() != n) variance_rad2_per_s2.resize(n);
  gyros_used_mask.resize(static_cast<size_t>(n));
  status.resize(static_cast<size_t>(n));
}

FuseResult FuseBatch::At(Eigen::Index k) const {
  FuseResult r;
  r.rate_rad_s = rate_rad_s(k);
  r.variance_rad2_per_s2 = variance_rad2_per_s2(k);
  r.gyros_used_mask = gyros_used_mask[static_cast<size_t>(k)];
  r.gyros_used = PopCount(r.gyros_used_mask);
  r.status = status[static_cast<size_t>(k)];
  return r;
}

int PopCount(std::uint64_t mask) { return __builtin_popcountll(mask); }

Fuser::Fuser(const FuserOptions& options, const ArrayNoiseModel& model)
    : model_(model), options_(options), name_(FuserKindName(options.kind)) {}

std::uint64_t Fuser::FiniteMask(const double* rates, int g) {
  std::uint64_t m = 0;
  for (int i = 0; i < g; ++i) {
    if (!std::isnan(rates[i])) m |= std::uint64_t{1} << i;
  }
  return m;
}

Status Fuser::ValidateTime(double t_s, double previous_t_s, bool has_previous, Eigen::Index epoch) const {
  if (!std::isfinite(t_s)) {
    std::ostringstream os;
    os << name_ << ": epoch " << epoch << ": time " << t_s << " s is not finite";
    return InvalidArgumentError(os.str());
  }
  if (has_previous && !(t_s > previous_t_s)) {
    std::ostringstream os;
    os.precision(17);
    os << name_ << ": epoch " << epoch << ": time " << t_s << " s is not after the previous epoch's " << previous_t_s
       << " s";
    return InvalidArgumentError(os.str());
  }
  return OkStatus();
}

StatusOr<FuseResult> Fuser::Update(double t_s, const Eigen::Ref<const Eigen::VectorXd>& rates_rad_s) {
  const int g = num_gyros();
  if (rates_rad_s.size() != g) {
    return InvalidArgumentError(name_ + ": epoch has " + std::to_string(rates_rad_s.size()) + " rates for " +
                                std::to_string(g) + " gyros");
  }
  VGYRO_RETURN_IF_ERROR(ValidateTime(t_s, last_t_s_, has_last_t_, epochs_));
  for (int i = 0; i < g; ++i) {
    if (std::isinf(rates_rad_s(i))) {
      std::ostringstream os;
      os << name_ << ": epoch " << epochs_ << ", gyro " << i << ": rate is infinite (use NaN for a missing sample)";
      return InvalidArgumentError(os.str());
    }
  }
  const std::uint64_t mask = FiniteMask(rates_rad_s.data(), g);
  const FuseResult r = DoUpdate(t_s, rates_rad_s.data(), mask);
  if (mask == 0) ++epochs_without_gyros_;
  has_last_t_ = true;
  last_t_s_ = t_s;
  ++epochs_;
  return r;
}

bool Fuser::TimesAreValid(const double* t, Eigen::Index n) const {
  // What ValidateTime checks epoch by epoch, without branches: finite, and after the previous epoch.
  bool ok = true;
  double prev = has_last_t_ ? last_t_s_ : -std::numeric_limits<double>::infinity();
  for (Eigen::Index k = 0; k < n; ++k) {
    ok &= std::isfinite(t[k]) & (t[k] > prev);
    prev = t[k];
  }
  return ok;
}

Status Fuser::BatchPrologue(const TimeAxis& time, const Eigen::Ref<const Eigen::MatrixXd>& rates, FuseBatch* out,
                            bool* all_finite) const {
  if (out == nullptr) return InvalidArgumentError(name_ + ": UpdateBatch needs an output");
  const int g = num_gyros();
  if (rates.rows() != g) {
    return InvalidArgumentError(name_ + ": batch has " + std::to_string(rates.rows()) + " rows for " +
                                std::to_string(g) + " gyros");
  }
  const Eigen::Index n = rates.cols();
  if (time.t == nullptr) {
    if (n > 0) VGYRO_RETURN_IF_ERROR(ValidateTime(time.t0, last_t_s_, has_last_t_, epochs_));
  } else if (!TimesAreValid(time.t, n)) {   // a fast scan first; the first bad epoch is then looked up
    double prev = last_t_s_;
    bool has_prev = has_last_t_;
    for (Eigen::Index k = 0; k < n; ++k) {
      VGYRO_RETURN_IF_ERROR(ValidateTime(time.t[k], prev, has_prev, epochs_ + k));
      prev = time.t[k];
      has_prev = true;
    }
  }
  *all_finite = AllFiniteRates(rates);
  if (!*all_finite) {
    for (Eigen::Index k = 0; k < n; ++k) {
      for (int i = 0; i < g; ++i) {
        if (std::isinf(rates(i, k))) {
          std::ostringstream os;
          os << name_ << ": epoch " << (epochs_ + k) << ", gyro " << i
             << ": rate is infinite (use NaN for a missing sample)";
          return InvalidArgumentError(os.str());
        }
      }
    }
  }
  return OkStatus();
}

Status Fuser::UpdateBatch(const Eigen::Ref<const Eigen::VectorXd>& t_s, const Eigen::Ref<const Eigen::MatrixXd>& rates,
                          FuseBatch* out) {
  if (t_s.size() != rates.cols()) {
    return InvalidArgumentError(name_ + ": batch has " + std::to_string(rates.cols()) + " epochs but " +
                                std::to_string(t_s.size()) + " times");
  }
  TimeAxis time;
  time.t = t_s.data();
  return RunBatch(time, rates, out);
}

Status Fuser::UpdateBatch(double t0_s, const Eigen::Ref<const Eigen::MatrixXd>& rates, FuseBatch* out) {
  TimeAxis time;
  time.t0 = t0_s;
  time.dt = sample_period_s();
  return RunBatch(time, rates, out);
}

Status Fuser::RunBatch(const TimeAxis& time, const Eigen::Ref<const Eigen::MatrixXd>& rates, FuseBatch* out) {
  bool all_finite = true;
  VGYRO_RETURN_IF_ERROR(BatchPrologue(time, rates, out, &all_finite));
  out->Resize(rates.cols());
  if (rates.cols() == 0) return OkStatus();
  DoUpdateBatch(time, rates, all_finite, out);
  if (!all_finite) CountEmptyEpochs(*out);
  has_last_t_ = true;
  last_t_s_ = time.At(rates.cols() - 1);
  epochs_ += rates.cols();
  return OkStatus();
}

void Fuser::DoUpdateBatch(const TimeAxis& time, const Eigen::Ref<const Eigen::MatrixXd>& rates, bool all_finite,
                          FuseBatch* out) {
  const int g = num_gyros();
  const std::uint64_t full = FullGyroMask(g);
  for (Eigen::Index k = 0; k < rates.cols(); ++k) {
    const double* col = rates.data() + k * rates.outerStride();
    const FuseResult r = DoUpdate(time.At(k), col, all_finite ? full : FiniteMask(col, g));
    out->rate_rad_s(k) = r.rate_rad_s;
    out->variance_rad2_per_s2(k) = r.variance_rad2_per_s2;
    out->gyros_used_mask[static_cast<size_t>(k)] = r.gyros_used_mask;
    out->status[static_cast<size_t>(k)] = r.status;
  }
}

void Fuser::CountEmptyEpochs(const FuseBatch& out) {
  for (FuseStatus s : out.status) {
    if (s == FuseStatus::kNoGyros) ++epochs_without_gyros_;
  }
}

void Fuser::Reset() {
  has_last_t_ = false;
  epochs_without_gyros_ = 0;
  last_t_s_ = 0.0;
  epochs_ = 0;
  DoReset();
}

StatusOr<PredictedNoise> Fuser::PredictedForSubset(std::uint64_t mask) {
  const std::uint64_t full = FullGyroMask(num_gyros());
  if (mask == 0) return InvalidArgumentError(name_ + ": empty gyro subset");
  if ((mask & ~full) != 0) return InvalidArgumentError(name_ + ": subset mask names gyros beyond " +
                                                       std::to_string(num_gyros()));
  return DoPredictedForSubset(mask);
}

StatusOr<std::unique_ptr<Fuser>> MakeFuser(const FuserOptions& options, const ArrayNoiseModel& model) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (model.num_gyros() < 1) return InvalidArgumentError("model has no gyros");
  if (model.num_gyros() > kMaxFuserGyros) {
    return InvalidArgumentError("a fuser takes at most " + std::to_string(kMaxFuserGyros) + " gyros, model has " +
                                std::to_string(model.num_gyros()));
  }
  if (options.kind == FuserKind::kKalman) {
    VGYRO_ASSIGN_OR_RETURN(auto kf, KalmanFuser::Create(options, model));
    return std::unique_ptr<Fuser>(std::move(kf));
  }
  VGYRO_ASSIGN_OR_RETURN(auto sf, StaticFuser::Create(options, model));
  return std::unique_ptr<Fuser>(std::move(sf));
}

}  // namespace vgyro
