// vgyro/filters/fuser.h: the virtual gyro. A Fuser turns one epoch of g gyro rates into one fused
// rate, with its predicted error variance and the list of gyros that were used (MATH.md §6, §7).
//
// Model (MATH.md §1): y_k = w_k 1 + b_k + v_k, v_k ~ N(0, R/T), b_{k+1} = b_k + u_k, u_k ~ N(0, Q T).
// Every fuser reports the noise of its output as a virtual gyro (Predicted()):
//   arw_psd_rad2_per_s   R_out, two-sided PSD of the output's white noise, rad^2/s
//   rrw_psd_rad2_per_s3  Q_out, PSD of the output's rate random walk (drift), rad^2/s^3
// Static combiners y_v = c'y (1'c = 1): R_out = c'Rc, Q_out = c'Qc. The Kalman filter: see kalman_fuser.h.
// FuseResult::variance_rad2_per_s2 is the predicted variance of (output - true rate) at that epoch:
// for a static combiner c'(R/T + P_b0 + (t - t_0) Q)c (the biases start at the model's b = 0 at the
// first epoch t_0 after construction or Reset(), with prior covariance P_b0 = initial_bias_std^2 I);
// for the Kalman filter its own posterior variance of w.
//
// Missing gyros: a NaN sample means "no measurement from this gyro at this epoch". The static
// combiners use the optimal weights of the remaining subset (cached per subset), the Kalman filter
// drops those measurement rows. Every output records which gyros it used (gyros_used_mask, bit i
// = gyro i, so g <= 64). If every gyro is missing the output is NaN with status kNoGyros and the
// stream continues. +-Inf, wrong sizes and non-increasing times are errors (kInvalidArgument) and
// leave the fuser unchanged.
//
// Example:
//   vgyro::FuserOptions opt;
//   opt.kind = vgyro::FuserKind::kOlc;
//   auto fuser = vgyro::MakeFuser(opt, model);                 // StatusOr<std::unique_ptr<Fuser>>
//   if (!fuser.ok()) return fuser.status();
//   auto r = (*fuser)->Update(t_s, rates_rad_s);               // StatusOr<FuseResult>
//   vgyro::FuseBatch out;
//   VGYRO_RETURN_IF_ERROR((*fuser)->UpdateBatch(t0_s, record_g_by_n, &out));   // t_k = t0 + k T
//   double r_out = (*fuser)->Predicted().arw_psd_rad2_per_s;
#ifndef VGYRO_FILTERS_FUSER_H_
#define VGYRO_FILTERS_FUSER_H_

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {

// The largest array a fuser takes (the used-gyro set is a 64-bit mask).
inline constexpr int kMaxFuserGyros = 64;

enum class FuserKind {
  kAverage,          // Method 1: c = 1/g
  kDiagonal,         // Method 2: Eq. 43 with diag(Q)
  kOlc,              // Method 3: Eq. 43, c = Q^-1 1 / (1'Q^-1 1)
  kOlcPinv,          // Eq. 54: Q^-1 replaced by a truncated pseudo-inverse (pinv_drop smallest singular values dropped)
  kOlcRegularized,   // Eq. 43 with Q + lambda tr(Q)/g I (ridge shrinkage toward the average)
  kOlcTau,           // Eq. 43 with the model's Allan covariance A(target_tau_s): minimum Allan variance at that tau
  kKalman,           // Bayard-Ploen Kalman filter (kalman_fuser.h)
};

// "average", "diagonal", "olc", "olc-pinv", "olc-reg", "olc-tau", "kalman".
const char* FuserKindName(FuserKind kind);
StatusOr<FuserKind> ParseFuserKind(const std::string& text);

// Multiplies min_i R_ii / T^2 to give the default q_w of the Kalman filter: the true rate may change by
// 100 times the best gyro's per-sample noise std in one sample (q_w T = 1e4 R_d,min). See docs/fusion.md.
inline constexpr double kDefaultKalmanQwFactor = 1e4;

// kKalman: what the filter does with the model's first-order Gauss-Markov terms (ExtraNoiseTerms
// gauss_markov_sigma_rad_s / gauss_markov_tau_s, per gyro).
enum class KalmanGaussMarkov {
  // One AR(1) state c_i per gyro with a Gauss-Markov term: c_{k+1} = phi c_k + eta, phi = e^(-dt/tc),
  // Var eta = sigma^2 (1 - phi^2), measured as y_i = w + b_i + c_i + v_i (docs/fusion.md). A model
  // without Gauss-Markov terms gives exactly the plain [w; b] filter.
  kStates,
  // The plain [w; b] filter: the Gauss-Markov terms are ignored (as before issue 12).
  kOff,
};
// "states", "off".
const char* KalmanGaussMarkovName(KalmanGaussMarkov mode);
StatusOr<KalmanGaussMarkov> ParseKalmanGaussMarkov(const std::string& text);

struct FuserOptions {
  FuserKind kind = FuserKind::kOlc;
  // kOlcPinv: number of smallest singular values of Q dropped (Eq. 54). A subset of s gyros drops min(n, s - 1).
  int pinv_drop = 1;
  // kOlcRegularized: lambda >= 0 in Q + lambda * tr(Q)/g * I (0 is plain OLC, large tends to the average).
  double regularization = 1e-3;
  // kOlcTau: the averaging time the weights are designed for, s (>= the sample period; 0 = unset, which
  // kOlcTau refuses). c = A^-1 1 / (1'A^-1 1) with A = R/tau + Q tau/3 + the model's extra terms
  // (models/theory.h) minimizes the output's Allan variance c'A(tau)c there; tau -> inf is OLC.
  double target_tau_s = 0.0;
  // kKalman: PSD of the random-walk model of the true rate, rad^2/s^3. 0 = default:
  // kDefaultKalmanQwFactor * min_i R_ii / T^2. Larger tracks faster with less lag; smaller smooths more.
  double kalman_q_w_rad2_per_s3 = 0.0;
  // kKalman: use the precomputed steady-state gain (cheap per epoch) instead of the time-varying filter.
  bool kalman_steady_state = false;
  // kKalman: Gauss-Markov terms of the model as filter states (default) or ignored.
  KalmanGaussMarkov kalman_gauss_markov = KalmanGaussMarkov::kStates;
  // kKalman: prior std of the true rate at the first epoch, rad/s. 0 = default 1e3 * sqrt(max_i R_ii / T).
  double initial_rate_std_rad_s = 0.0;
  // Prior std of each gyro's bias at the first epoch, rad/s (the model's b_0; the simulator uses 0).
  // Enters every fuser's variance and the Kalman filter's prior.
  double initial_bias_std_rad_s = 0.0;
  // Subset weights / gains kept per set of available gyros; the cache is cleared when it is full.
  int max_cached_subsets = 1024;

  Status Validate() const;
};

// Noise of the fused output as a virtual gyro.
struct PredictedNoise {
  double arw_psd_rad2_per_s = std::numeric_limits<double>::quiet_NaN();    // R_out
  double rrw_psd_rad2_per_s3 = std::numeric_limits<double>::quiet_NaN();   // Q_out
};

enum class FuseStatus : std::uint8_t {
  kAllGyros = 0,   // every gyro contributed
  kSubset = 1,     // some gyros were missing (NaN): optimal for the ones that remained
  kFallback = 2,   // subset whose optimal weights are undefined (singular / indefinite model): plain average used
  kNoGyros = 3,    // every gyro missing: rate and variance are NaN
};
const char* FuseStatusName(FuseStatus status);

struct FuseResult {
  double rate_rad_s = std::numeric_limits<double>::quiet_NaN();
  double variance_rad2_per_s2 = std::numeric_limits<double>::quiet_NaN();  // predicted Var(rate - true rate)
  std::uint64_t gyros_used_mask = 0;   // bit i: gyro i contributed
  int gyros_used = 0;                  // popcount of the mask
  FuseStatus status = FuseStatus::kNoGyros;
};

// Outputs of UpdateBatch, one entry per epoch. Reused across calls without reallocating when n is unchanged.
struct FuseBatch {
  Eigen::VectorXd rate_rad_s;
  Eigen::VectorXd variance_rad2_per_s2;
  std::vector<std::uint64_t> gyros_used_mask;
  std::vector<FuseStatus> status;

  Eigen::Index size() const { return rate_rad_s.size(); }
  void Resize(Eigen::Index n);
  FuseResult At(Eigen::Index k) const;
};

// All gyros of an array of g (g <= 64).
inline std::uint64_t FullGyroMask(int g) { return g >= 64 ? ~std::uint64_t{0} : ((std::uint64_t{1} << g) - 1); }
int PopCount(std::uint64_t mask);

// The abstract fuser. Public methods validate their input once and call the private hooks (NVI).
class Fuser {
 public:
  virtual ~Fuser() = default;
  Fuser(const Fuser&) = delete;
  Fuser& operator=(const Fuser&) = delete;

  // One epoch: rates_rad_s has g entries (NaN = missing gyro). t_s must be finite and increase.
  StatusOr<FuseResult> Update(double t_s, const Eigen::Ref<const Eigen::VectorXd>& rates_rad_s);
  // A block of epochs, rates g x N (column k = epoch k), times t_s (size N, increasing).
  Status UpdateBatch(const Eigen::Ref<const Eigen::VectorXd>& t_s, const Eigen::Ref<const Eigen::MatrixXd>& rates_rad_s,
                     FuseBatch* out);
  // The same with times t0_s + k T (T = the model's sample period).
  Status UpdateBatch(double t0_s, const Eigen::Ref<const Eigen::MatrixXd>& rates_rad_s, FuseBatch* out);
  // Back to the state right after construction (the next epoch is a first epoch again).
  void Reset();

  // Output noise with every gyro available.
  PredictedNoise Predicted() const { return predicted_; }
  // Output noise when only the gyros in mask are available (kInvalidArgument for an empty or out-of-range
  // mask, kFailedPrecondition when the model cannot give optimal weights for that subset).
  StatusOr<PredictedNoise> PredictedForSubset(std::uint64_t mask);

  // "average", "diagonal", "olc", "olc-pinv", "olc-reg", "kalman".
  const std::string& name() const { return name_; }
  // One line with the settings, e.g. "kalman (time-varying, q_w = 1.1e-3 rad^2/s^3)".
  virtual std::string Describe() const { return name_; }
  FuserKind kind() const { return options_.kind; }
  const FuserOptions& options() const { return options_; }
  // Static combiners: the weights c (size g, sum 1) with every gyro available. The Kalman filter: empty.
  const Eigen::VectorXd& weights() const { return weights_; }
  int num_gyros() const { return model_.num_gyros(); }
  double sample_period_s() const { return model_.sample_period_s(); }
  const ArrayNoiseModel& model() const { return model_; }
  // Epochs processed since construction or Reset().
  std::int64_t epochs() const { return epochs_; }
  // Of those, epochs where every gyro was missing (output NaN, status kNoGyros).
  std::int64_t epochs_without_gyros() const { return epochs_without_gyros_; }

 protected:
  Fuser(const FuserOptions& options, const ArrayNoiseModel& model);
  // Epoch times of a batch: t[k] if t is given, else t0 + k dt.
  struct TimeAxis {
    const double* t = nullptr;
    double t0 = 0.0;
    double dt = 0.0;
    double At(Eigen::Index k) const { return t ? t[k] : t0 + static_cast<double>(k) * dt; }
  };
  // Mask of the finite entries of one epoch.
  static std::uint64_t FiniteMask(const double* rates, int g);

  ArrayNoiseModel model_;
  FuserOptions options_;
  std::string name_;
  Eigen::VectorXd weights_;
  PredictedNoise predicted_;

 private:
  // One validated epoch; mask = the gyros with finite samples (may be 0).
  virtual FuseResult DoUpdate(double t_s, const double* rates, std::uint64_t mask) = 0;
  // A validated block; all_finite tells that no entry is NaN. Default: DoUpdate per column.
  virtual void DoUpdateBatch(const TimeAxis& time, const Eigen::Ref<const Eigen::MatrixXd>& rates, bool all_finite,
                             FuseBatch* out);
  virtual void DoReset() = 0;
  // mask is non-empty and within range.
  virtual StatusOr<PredictedNoise> DoPredictedForSubset(std::uint64_t mask) = 0;

  Status ValidateTime(double t_s, double previous_t_s, bool has_previous, Eigen::Index epoch) const;
  // True when ValidateTime would pass every epoch of t[0..n) after the last one seen.
  bool TimesAreValid(const double* t, Eigen::Index n) const;
  void CountEmptyEpochs(const FuseBatch& out);
  Status BatchPrologue(const TimeAxis& time, const Eigen::Ref<const Eigen::MatrixXd>& rates, FuseBatch* out,
                       bool* all_finite) const;
  // Both UpdateBatch forms after their own checks: validate, fuse, count, remember the last time.
  Status RunBatch(const TimeAxis& time, const Eigen::Ref<const Eigen::MatrixXd>& rates, FuseBatch* out);

  bool has_last_t_ = false;
  double last_t_s_ = 0.0;
  std::int64_t epochs_ = 0;
  std::int64_t epochs_without_gyros_ = 0;
};

// Builds the fuser of options.kind for the model. kInvalidArgument for bad options or g > 64;
// kFailedPrecondition when the model cannot support it (e.g. OLC on a singular or indefinite Q:
// the message suggests olc-pinv / olc-reg; Kalman on a model that is not PSD).
StatusOr<std::unique_ptr<Fuser>> MakeFuser(const FuserOptions& options, const ArrayNoiseModel& model);

}  // namespace vgyro

#endif  // VGYRO_FILTERS_FUSER_H_
