// vgyro/filters/imu_fuser.h: the virtual IMU, the 3-axis form of the fusers (issue 18, docs/fusion.md §IMU).
//
// Model: m single-axis gyros with unit sensing axes (rows of H, m x 3, body frame),
//   y_k = H w_k + b_k + v_k,  v_k ~ N(0, R/T),  b_{k+1} = b_k + u_k,  u_k ~ N(0, Q T)
// (R, Q: the m x m ArrayNoiseModel, cross-axis correlations included). The paper's case is H = 1.
//
// Static combiners w_hat = W y with W H = I (unbiased for any rate):
//   W = (H'M^-1 H)^-1 H'M^-1 with M = Q (olc: minimum drift, drift covariance (H'Q^-1 H)^-1),
//   M = diag(Q) (diagonal), M = I (average: least squares), M = Q + lambda tr(Q)/m I (olc-reg),
//   M = A(target_tau_s) (olc-tau: the model's m x m Allan covariance at that tau, target_tau_weights.h; the
//   output's 3 x 3 Allan covariance at tau, W A W', is then the minimum (H'A^-1 H)^-1 in the matrix order,
//   so every axis's Allan variance and their trace are minimal at once; OLC as tau -> inf, the R-weighted
//   least squares as tau -> T when Q T^2 << R).
//   Output noise: ARW covariance W R W' (rad^2/s), drift covariance W Q W' (rad^2/s^3).
// Kalman filter: state [w (3); b (m)], w a random walk with PSD q_w I_3; measurement [H I]. Steady state
// (closed form, as kalman_fuser.h with z = H w + b, Qz = q_w T H H' + Q T): the drift of its error is
// (I/q_w + H'Q^-1 H)^-1 -> (H'Q^-1 H)^-1 as q_w grows; its white level at Nyquist N R N' tends to
// the bound (H'R^-1 H)^-1 for q_w T >> the white noise of one epoch.
// Gauss-Markov states (FuserOptions::kalman_gauss_markov = kStates, the default; as kalman_fuser.h): each
// gyro i that KalmanGaussMarkovGyros picks gets a state c_i, x = [w; b; c], c_{k+1} = phi_i c_k + eta,
// phi_i = e^(-dt/tc_i), Var eta = sigma_i^2 (1 - phi_i^2), prior Var c_i = sigma_i^2, and the measured row
// of gyro i is y_i = H_i w + b_i + c_i + v_i. The steady state solves the DARE of the observable part
// o = [z_S; c_S] numerically (SolveGaussMarkovObservableFilter, shared with the single-axis filter); the gain
// of [w; b] is Lambda K_oz with the same Lambda, so the drift (rrw) is unchanged and the white level uses
// N = Gamma S_z (I + A_o)^-1 K_o (A_o the closed loop). A model without Gauss-Markov terms (or kOff) gives
// exactly the plain filter. The exact Allan covariance (imu_kalman_allan.h) does not cover these states.
// All solves are LDLT / LLT; no matrix is inverted.
//
// Missing gyros (NaN) as for the single-axis fusers; a subset whose axes no longer span 3 independent
// directions (rank of H_S < 3) gives a NaN rate with status kRankDeficient, never a wrong rate. Gyros can
// also be excluded on purpose (SetExcluded, e.g. by fault isolation, imu_fdi.h).
//
// Example:
//   vgyro::FuserOptions opt;  opt.kind = vgyro::FuserKind::kOlc;
//   auto f = vgyro::MakeImuFuser(opt, model, geometry.H());
//   auto r = (*f)->Update(t_s, y);        // r->rate_rad_s (3), r->covariance_rad2_per_s2 (3 x 3)
#ifndef VGYRO_FILTERS_IMU_FUSER_H_
#define VGYRO_FILTERS_IMU_FUSER_H_

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "vgyro/core/status.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {

enum class ImuFuseStatus : std::uint8_t {
  kAllGyros = 0,       // every (non-excluded) gyro contributed
  kSubset = 1,         // some gyros missing or excluded: optimal for the rest
  kRankDeficient = 2,  // the remaining gyros span fewer than 3 axes: rate NaN
  kNoGyros = 3,        // every gyro missing: rate NaN
};
const char* ImuFuseStatusName(ImuFuseStatus status);

// Noise of the fused 3-axis output as a virtual IMU.
struct ImuPredictedNoise {
  Eigen::Matrix3d arw_psd_rad2_per_s = Eigen::Matrix3d::Constant(std::numeric_limits<double>::quiet_NaN());
  Eigen::Matrix3d rrw_psd_rad2_per_s3 = Eigen::Matrix3d::Constant(std::numeric_limits<double>::quiet_NaN());
};

struct ImuFuseResult {
  Eigen::Vector3d rate_rad_s = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  Eigen::Matrix3d covariance_rad2_per_s2 = Eigen::Matrix3d::Constant(std::numeric_limits<double>::quiet_NaN());
  std::uint64_t gyros_used_mask = 0;
  int gyros_used = 0;
  ImuFuseStatus status = ImuFuseStatus::kNoGyros;
};

// UpdateBatch output: column k = epoch k. variance = the diagonal of the predicted covariance.
struct ImuFuseBatch {
  Eigen::Matrix<double, 3, Eigen::Dynamic> rate_rad_s;
  Eigen::Matrix<double, 3, Eigen::Dynamic> variance_rad2_per_s2;
  std::vector<std::uint64_t> gyros_used_mask;
  std::vector<ImuFuseStatus> status;
  Eigen::Index size() const { return rate_rad_s.cols(); }
  void Resize(Eigen::Index n);
};

// W = (H'M^-1 H)^-1 H'M^-1 for a symmetric positive definite M (m x m) and H (m x r); LDLT of M, LLT of
// H'M^-1 H. kFailedPrecondition when M is not positive definite or H has rank < r.
StatusOr<Eigen::MatrixXd> MinimumVarianceUnbiasedWeights(const Eigen::MatrixXd& M, const Eigen::MatrixXd& H);

class ImuFuser {
 public:
  virtual ~ImuFuser() = default;
  ImuFuser(const ImuFuser&) = delete;
  ImuFuser& operator=(const ImuFuser&) = delete;

  // One epoch, m rates (NaN = missing). Same validation as Fuser::Update.
  StatusOr<ImuFuseResult> Update(double t_s, const Eigen::Ref<const Eigen::VectorXd>& rates_rad_s);
  // m x N block with times t_s (increasing).
  Status UpdateBatch(const Eigen::Ref<const Eigen::VectorXd>& t_s, const Eigen::Ref<const Eigen::MatrixXd>& rates,
                     ImuFuseBatch* out);
  void Reset();

  // Gyros never used from now on (e.g. isolated as faulty). 0 = none. A static fuser recomputes its weights
  // for the rest; the Kalman filter drops their measurement rows.
  void SetExcluded(std::uint64_t mask) { excluded_ = mask & FullGyroMask(num_gyros()); }
  std::uint64_t excluded() const { return excluded_; }

  ImuPredictedNoise Predicted() const { return predicted_; }
  // kInvalidArgument for a bad mask, kFailedPrecondition when that subset spans fewer than 3 axes.
  virtual StatusOr<ImuPredictedNoise> PredictedForSubset(std::uint64_t mask) = 0;

  const std::string& name() const { return name_; }
  virtual std::string Describe() const { return name_ + " (3-axis)"; }
  FuserKind kind() const { return options_.kind; }
  // Static combiners: W (3 x m) with every gyro available; Kalman: empty.
  const Eigen::MatrixXd& weights() const { return weights_; }
  const Eigen::MatrixXd& H() const { return H_; }
  int num_gyros() const { return model_.num_gyros(); }
  const ArrayNoiseModel& model() const { return model_; }
  std::int64_t epochs() const { return epochs_; }

 protected:
  ImuFuser(const FuserOptions& options, const ArrayNoiseModel& model, const Eigen::MatrixXd& H);
  std::vector<int> Indices(std::uint64_t mask) const;

  ArrayNoiseModel model_;
  FuserOptions options_;
  Eigen::MatrixXd H_;
  std::string name_;
  Eigen::MatrixXd weights_;
  ImuPredictedNoise predicted_;
  std::uint64_t excluded_ = 0;

  // Default: DoUpdate per column (derived classes may call it for blocks with missing gyros).
  virtual void DoUpdateBatch(const Eigen::Ref<const Eigen::VectorXd>& t_s, const Eigen::Ref<const Eigen::MatrixXd>& rates,
                             bool all_finite, ImuFuseBatch* out);

 private:
  virtual ImuFuseResult DoUpdate(double t_s, const double* rates, std::uint64_t mask) = 0;
  virtual void DoReset() = 0;
  Status CheckEpoch(double t_s, const double* rates, Eigen::Index epoch, double prev, bool has_prev) const;

  bool has_last_t_ = false;
  double last_t_s_ = 0.0;
  std::int64_t epochs_ = 0;
};

// Static 3-axis combiner (average, diagonal, olc, olc-reg, olc-tau). olc-pinv has no 3-axis form
// (kUnimplemented is not a code here: kInvalidArgument naming the alternatives).
class StaticImuFuser final : public ImuFuser {
 public:
  static StatusOr<std::unique_ptr<StaticImuFuser>> Create(const FuserOptions& options, const ArrayNoiseModel& model,
                                                          const Eigen::MatrixXd& H);
  StatusOr<ImuPredictedNoise> PredictedForSubset(std::uint64_t mask) override;
  // W (3 x m, zero columns outside mask) for a subset.
  StatusOr<Eigen::MatrixXd> SubsetWeights(std::uint64_t mask);
  std::string Describe() const override;
  // olc-tau: the 3 x 3 Allan covariance W A(target_tau_s) W' of the output at its design tau, (rad/s)^2
  // (every kind: W A W' at target_tau_s when that is set, NaN otherwise).
  Eigen::Matrix3d PredictedAllanCovarianceAtTarget() const;

 private:
  struct Combination {
    std::vector<int> gyros;
    Eigen::MatrixXd W;              // 3 x s
    Eigen::Matrix3d white_cov;      // W (R/T + P_b0) W'
    Eigen::Matrix3d drift_psd;      // W Q W'
    Eigen::Matrix3d arw_psd;        // W R W'
    bool ok = false;                // false: rank < 3 (or M not positive definite on the subset)
    std::string why;
  };
  StaticImuFuser(const FuserOptions& o, const ArrayNoiseModel& m, const Eigen::MatrixXd& H) : ImuFuser(o, m, H) {}
  Combination MakeCombination(std::uint64_t mask) const;
  const Combination& Lookup(std::uint64_t mask);
  ImuFuseResult DoUpdate(double t_s, const double* rates, std::uint64_t mask) override;
  void DoUpdateBatch(const Eigen::Ref<const Eigen::VectorXd>& t_s, const Eigen::Ref<const Eigen::MatrixXd>& rates,
                     bool all_finite, ImuFuseBatch* out) override;
  void DoReset() override { started_ = false; }

  std::uint64_t full_mask_ = 0;
  Eigen::MatrixXd allan_cov_;   // olc-tau (or target_tau_s set): the model's A(target_tau_s), m x m
  Combination full_;
  std::unordered_map<std::uint64_t, Combination> cache_;
  bool started_ = false;
  double t0_s_ = 0.0;
};

// The converged 3-axis Kalman filter when exactly `gyros` are measured.
struct ImuKalmanSteadyState {
  std::vector<int> gyros;
  Eigen::MatrixXd gain;              // (3 + m) x s
  Eigen::MatrixXd dc_weights;        // Gamma (3 x s): low-frequency weighting of the output
  Eigen::MatrixXd nyquist_weights;   // N (3 x s): weighting at the Nyquist frequency
  Eigen::Matrix3d stationary_covariance;   // Gamma P_z Gamma'
  Eigen::Matrix3d static_drift_psd;        // Gamma Q_SS Gamma' (drift of the output on static data)
  ImuPredictedNoise noise;                 // arw = N R N', rrw = (I - Gamma H)q_w(I - Gamma H)' + Gamma Q Gamma'
  std::int64_t convergence_epochs = 0;
  // The gain of z = H_S w + b_S in its modes: K_z = mode_to_z diag(mode_gains) z_to_mode (s x s each,
  // z_to_mode = mode_to_z^-1), so I - K_z has the real poles 1 - mode_gains (in (0, 1)). Used by the exact
  // Allan covariance of the output (imu_kalman_allan.h).
  // Empty for a filter with Gauss-Markov states (its closed loop is not I - K_z).
  Eigen::VectorXd mode_gains;
  Eigen::MatrixXd mode_to_z;
  Eigen::MatrixXd z_to_mode;
  Eigen::MatrixXd z_covariance;            // posterior covariance of z_S = H_S w + b_S, (rad/s)^2
  // Gauss-Markov states (imu_fuser.h above). gauss_markov: the filter has them (gain has 3 + m + n_c rows,
  // n_c = KalmanGaussMarkovGyros; rows of unmeasured gyros' c are 0). gm_gyros: the measured ones, the
  // order of c_S in the observable filter o = [z_S; c_S], o_k = observable_closed_loop o_{k-1} +
  // observable_gain y_k (both empty without Gauss-Markov states).
  bool gauss_markov = false;
  std::vector<int> gm_gyros;
  Eigen::MatrixXd observable_gain;
  Eigen::MatrixXd observable_closed_loop;
  int doubling_iterations = 0;
};

StatusOr<ImuKalmanSteadyState> SolveImuKalmanSteadyState(const ArrayNoiseModel& model, const Eigen::MatrixXd& H,
                                                         double q_w_rad2_per_s3, const std::vector<int>& gyros,
                                                         KalmanGaussMarkov gm = KalmanGaussMarkov::kStates);

class KalmanImuFuser final : public ImuFuser {
 public:
  static StatusOr<std::unique_ptr<KalmanImuFuser>> Create(const FuserOptions& options, const ArrayNoiseModel& model,
                                                          const Eigen::MatrixXd& H);
  StatusOr<ImuPredictedNoise> PredictedForSubset(std::uint64_t mask) override;
  double q_w_rad2_per_s3() const { return q_w_; }
  const ImuKalmanSteadyState& full_steady_state() const { return full_ss_; }
  bool using_steady_gain() const { return switched_; }
  // [w_hat (3); b_hat (m); c_hat (n_c)] (rad/s) after the last epoch.
  const Eigen::VectorXd& state() const { return x_; }
  // Posterior covariance of the state after the last time-varying epoch, (rad/s)^2.
  const Eigen::MatrixXd& covariance() const { return P_; }
  // The gyros with a Gauss-Markov state (their c's follow the b's in the state, in this order).
  const std::vector<int>& gauss_markov_gyros() const { return gm_gyros_; }
  // Gain (3 + m + n_c) x s of the last time-varying update.
  const Eigen::MatrixXd& last_gain() const { return last_gain_; }
  std::string Describe() const override;

 private:
  KalmanImuFuser(const FuserOptions& o, const ArrayNoiseModel& m, const Eigen::MatrixXd& H) : ImuFuser(o, m, H) {}
  Status Init();
  ImuFuseResult TimeVarying(double dt_s, const double* rates, std::uint64_t mask);
  ImuFuseResult SteadyState(double dt_s, const double* rates, std::uint64_t mask);
  ImuFuseResult DoUpdate(double t_s, const double* rates, std::uint64_t mask) override;
  void DoReset() override;

  double q_w_ = 0.0;
  int m_ = 0;
  Eigen::MatrixXd R_d_, P0_, P_, last_gain_;
  Eigen::VectorXd x_, nu_;
  ImuKalmanSteadyState full_ss_;
  std::unordered_map<std::uint64_t, ImuKalmanSteadyState> ss_cache_;
  bool started_ = false, switched_ = false;
  double last_t_s_ = 0.0;
  std::int64_t tv_epochs_ = 0;
  Eigen::Matrix3d rw_cov_ = Eigen::Matrix3d::Zero();
  std::vector<int> gm_gyros_;            // gyros with a Gauss-Markov state
  std::vector<int> gm_col_;              // per gyro: its c's column in the state, or -1
  Eigen::VectorXd gm_sigma2_, gm_tau_s_; // per Gauss-Markov state
  Eigen::VectorXd gm_phi_;               // e^(-dt/tc) for dt = gm_phi_dt_
  double gm_phi_dt_ = -1.0;
  const Eigen::VectorXd& GaussMarkovPhi(double dt_s);
};

// Builds the 3-axis fuser of options.kind. H is m x 3 (m = model.num_gyros()) with rank 3.
StatusOr<std::unique_ptr<ImuFuser>> MakeImuFuser(const FuserOptions& options, const ArrayNoiseModel& model,
                                                 const Eigen::MatrixXd& H);

}  // namespace vgyro

#endif  // VGYRO_FILTERS_IMU_FUSER_H_
