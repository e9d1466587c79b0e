// vgyro/filters/kalman_fuser.h: the Kalman-filter virtual gyro (Bayard-Ploen, MATH.md §7).
//
// State x = [w; b_1..b_g], x_{k+1} = x_k + u_k, u_k ~ N(0, blkdiag(q_w dt, Q dt)) (dt = time step, s),
// measurement y_k = [1 I] x_k + v_k, v_k ~ N(0, R/T). Output: the estimate of w and its posterior variance.
// Time-varying mode: Joseph-form update, P symmetrized, the innovation covariance factored with LLT
// (never inverted); NaN gyros drop their measurement rows. Steady-state mode: the gain of the
// converged filter, precomputed per set of available gyros (kept in a small cache). The steady-state
// mode starts time-varying and switches to the constant gain once the time-varying gain has converged
// (KalmanSteadyState::convergence_epochs): the common mode is unobservable, so an offset picked up
// with a wrong gain during the start-up transient would never decay.
//
// Steady state (derivation in docs/fusion.md). The common mode (w up, every b down) is unobservable, so
// the covariance of x grows without bound, but z = w 1 + b (what the gyros see) is fully observable:
// with Qz = q_w T 11' + Q T, R_d = R/T = L L' and Qz_w = L^-1 Qz L^-T = U diag(q) U', the prior
// covariance of z is L U diag(x) U' L' with x = (q + sqrt(q^2 + 4 q))/2 (closed form of the DARE
// with F = H = I), the z gain K_z = L U diag(x/(1+x)) U' L^-1, and the gain of the full state is
// K = Lambda K_z, Lambda = Cov(u, Hu) Var(Hu)^-1 = [q_w T 1'; Q T] Qz^-1. Row 0 of Lambda is
// gamma' = q_w T 1'Qz^-1, the weighting of the array at low frequency (sum gamma = q_w s/(1 + q_w s)).
// Predicted noise of the output as a virtual gyro:
//   rrw = (1/q_w + 1'Q^-1 1)^-1 = q_w (1 - sum gamma)   (the random walk of the error of w; -> OLC's
//         1/(1'Q^-1 1) as q_w grows; on static data the part due to the gyros alone is gamma'Q gamma)
//   arw = T * |G(-1) L|^2, G(z) the steady-state transfer from y to w_hat, evaluated at the Nyquist
//         frequency: the level of the output's response to the white noise there, where the filter
//         weights the array like R^-1 (-> the bound 1/(1'R^-1 1) when q_w T >> 1/(1'R_d^-1 1)). For a
//         small q_w the filter also smooths the rate, and this level falls below what an Allan fit of
//         a slowly varying output sees; use the lag table in docs/fusion.md for that regime.
//
// Gauss-Markov states (FuserOptions::kalman_gauss_markov = kStates, the default). Each gyro i whose model
// has a first-order Gauss-Markov term (sigma_i, tc_i) gets a state c_i: x = [w; b; c], c_{k+1} = phi_i c_k +
// eta, phi_i = e^(-dt/tc_i), Var eta = sigma_i^2 (1 - phi_i^2), prior Var c_i = sigma_i^2 (stationary), and
// y_i = w + b_i + c_i + v_i. The observable part is o = [z; c] (z = w 1 + b as above); its DARE has no
// closed form any more (F_o = blkdiag(I, diag(phi))), so the steady state solves it numerically (a
// structure-preserving doubling algorithm, quadratic convergence), and the gain of the full state is
// [Lambda K_oz; K_oc] with the same Lambda (the increments of [w; b] are independent of the c's). The
// output is still w_hat = gamma'z_hat + const, so rrw is unchanged; arw uses G(-1) = gamma' S_z (I +
// A_o)^-1 K_o with A_o = (I - K_o H_o) F_o the closed loop. A model without Gauss-Markov terms (or kOff)
// gives exactly the plain filter above.
//
// Example:
//   vgyro::FuserOptions opt;
//   opt.kind = vgyro::FuserKind::kKalman;         // q_w default: 1e4 min R_ii / T^2
//   auto kf = vgyro::KalmanFuser::Create(opt, model);
//   auto r = (*kf)->Update(t_s, y);               // r->rate_rad_s, r->variance_rad2_per_s2 (= P_ww)
#ifndef VGYRO_FILTERS_KALMAN_FUSER_H_
#define VGYRO_FILTERS_KALMAN_FUSER_H_

#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "vgyro/filters/fuser.h"

namespace vgyro {

// The default q_w: kDefaultKalmanQwFactor * min_i R_ii / T^2, rad^2/s^3.
double DefaultKalmanQw(const ArrayNoiseModel& model);

// The gyros (ascending) that get a Gauss-Markov state under `mode`: those whose extra terms have
// gauss_markov_sigma_rad_s > 0 and gauss_markov_tau_s > 0 (none for kOff).
std::vector<int> KalmanGaussMarkovGyros(const ArrayNoiseModel& model, KalmanGaussMarkov mode);

// The part of a Kalman fuser's Describe() about its Gauss-Markov states: ", Gauss-Markov states for a, b" when
// `gm_gyros` is not empty, ", the model's Gauss-Markov terms ignored" when it is but the model has such terms,
// else "".
std::string DescribeGaussMarkovStates(const ArrayNoiseModel& model, const std::vector<int>& gm_gyros);

// The converged filter when exactly `gyros` (ascending indices) are measured.
struct KalmanSteadyState {
  std::vector<int> gyros;                 // measured gyros
  // Gain (g + 1 + n_c) x s, x += gain * (y_S - H_S x): rows [w; b_1..b_g; c], n_c = the filter's
  // Gauss-Markov states (KalmanGaussMarkovGyros; rows of unmeasured gyros' c are 0).
  Eigen::MatrixXd gain;
  Eigen::VectorXd dc_weights;             // gamma (size s): low-frequency weighting of the output
  Eigen::RowVectorXd nyquist_weights;     // G(-1) (size s): weighting at the Nyquist frequency
  Eigen::MatrixXd z_covariance;           // posterior covariance of z_S = w 1 + b_S, (rad/s)^2
  double stationary_variance_rad2_per_s2 = 0.0;  // gamma' P_z gamma: the bounded part of Var(w_hat - w)
  double static_drift_psd_rad2_per_s3 = 0.0;     // gamma' Q_SS gamma (drift of the output on static data)
  PredictedNoise noise;                   // arw (Nyquist) and rrw, see above
  // Epochs the time-varying filter needs from a first epoch until its gain equals `gain` (relative
  // error about e^-20; capped at kMaxKalmanWarmupEpochs when a direction of Q has no drift).
  std::int64_t convergence_epochs = 0;
  // T / min(d): the slowest time constant of the filter, s. The output weights the array like R^-1 at
  // time scales well below it and like OLC's Q^-1 1 above it, so its Allan curve is not a plain
  // R/tau + Q tau/3: fit its drift at tau >= a few times this (docs/fusion.md).
  double slowest_time_constant_s = 0.0;
  // The observable filter, o = [z_S; c_S] (c_S: the Gauss-Markov states of the measured gyros, in the
  // order of gm_gyros): o_k = observable_closed_loop o_{k-1} + observable_gain y_k, w_hat = gamma'z_hat.
  // Without Gauss-Markov states, observable_gain = K_z and observable_closed_loop = I - K_z.
  std::vector<int> gm_gyros;                 // measured gyros with a Gauss-Markov state
  Eigen::MatrixXd observable_gain;           // (s + n_c) x s
  Eigen::MatrixXd observable_closed_loop;    // (s + n_c) x (s + n_c)
  int doubling_iterations = 0;               // of the numerical DARE (0: the closed form was used)
};

// The observable part o = [z_S; c_S] of the converged filter with Gauss-Markov states, shared by this
// filter and the 3-axis one (imu_fuser.h): z_S = what the measured gyros see without their Gauss-Markov
// terms (s x s process noise Qz per epoch), c_S the Gauss-Markov states of the measured gyros in
// filter_gm (ascending), F_o = blkdiag(I, diag(phi)), H_o = [I E], measurement noise R_d (s x s).
struct GaussMarkovObservableFilter {
  std::vector<int> gm_gyros;        // measured gyros with a Gauss-Markov state (ascending)
  Eigen::VectorXd phi;              // diagonal of F_o (s + n_c): 1 for z, e^(-T/tc) for c
  Eigen::MatrixXd H;                // H_o, s x (s + n_c)
  Eigen::MatrixXd gain;             // K_o = X H_o'(H_o X H_o' + R_d)^-1, (s + n_c) x s (X: the prior covariance)
  Eigen::MatrixXd posterior;        // (I - K_o H_o) X
  Eigen::MatrixXd closed_loop;      // (I - K_o H_o) F_o
  int doubling_iterations = 0;
  double spectral_radius = 1.0;     // of closed_loop
};

// kFailedPrecondition when R_d is not positive definite or the doubling does not converge.
StatusOr<GaussMarkovObservableFilter> SolveGaussMarkovObservableFilter(const ArrayNoiseModel& model,
                                                                       const std::vector<int>& gyros,
                                                                       const std::vector<int>& filter_gm,
                                                                       const Eigen::MatrixXd& Qz,
                                                                       const Eigen::MatrixXd& R_d);

// Steady-state mode runs the time-varying filter for the first convergence_epochs epochs (at most this).
inline constexpr std::int64_t kMaxKalmanWarmupEpochs = std::int64_t{1} << 20;

// kFailedPrecondition when R_SS is not positive definite or Qz is singular, or the numerical DARE of
// the Gauss-Markov filter does not converge.
StatusOr<KalmanSteadyState> SolveKalmanSteadyState(const ArrayNoiseModel& model, double q_w_rad2_per_s3,
                                                   const std::vector<int>& gyros,
                                                   KalmanGaussMarkov gm = KalmanGaussMarkov::kStates);

class KalmanFuser final : public Fuser {
 public:
  static StatusOr<std::unique_ptr<KalmanFuser>> Create(const FuserOptions& options, const ArrayNoiseModel& model);

  double q_w_rad2_per_s3() const { return q_w_; }
  bool steady_state() const { return options_.kalman_steady_state; }
  // Steady-state mode: true once the warm-up is over and the constant gain is in use.
  bool using_steady_gain() const { return switched_; }
  // The gyros with a Gauss-Markov state (their c's follow the b's in the state, in this order).
  const std::vector<int>& gauss_markov_gyros() const { return gm_gyros_; }
  // [w_hat; b_hat; c_hat] (rad/s) after the last epoch.
  const Eigen::VectorXd& state() const { return x_; }
  // Posterior covariance of the state after the last epoch (time-varying mode; (rad/s)^2).
  const Eigen::MatrixXd& covariance() const { return P_; }
  // Gain (g + 1 + n_c) x s of the last time-varying update (s = gyros used then).
  Eigen::MatrixXd LastGain() const;
  // The steady state with every gyro measured.
  const KalmanSteadyState& full_steady_state() const { return full_ss_; }
  std::string Describe() const override;

 private:
  KalmanFuser(const FuserOptions& options, const ArrayNoiseModel& model) : Fuser(options, model) {}
  Status Init();
  // First epoch, or every epoch in time-varying mode.
  FuseResult TimeVaryingUpdate(double dt_s, const double* rates, std::uint64_t mask);
  FuseResult SteadyStateUpdate(double dt_s, const double* rates, std::uint64_t mask);
  const KalmanSteadyState* LookupSteadyState(std::uint64_t mask);

  FuseResult DoUpdate(double t_s, const double* rates, std::uint64_t mask) override;
  void DoReset() override;
  StatusOr<PredictedNoise> DoPredictedForSubset(std::uint64_t mask) override;

  double q_w_ = 0.0;
  int g_ = 0;
  std::vector<int> gm_gyros_;       // gyros with a Gauss-Markov state
  std::vector<int> gm_col_;         // per gyro: its c's column in the state, or -1
  Eigen::VectorXd gm_sigma2_, gm_tau_s_;  // per Gauss-Markov state
  Eigen::VectorXd gm_phi_;          // e^(-dt/tc) for dt = gm_phi_dt_ (recomputed when dt changes)
  double gm_phi_dt_ = -1.0;
  const Eigen::VectorXd& GaussMarkovPhi(double dt_s);
  Eigen::MatrixXd R_d_;        // R / T
  Eigen::MatrixXd P0_;
  KalmanSteadyState full_ss_;
  std::unordered_map<std::uint64_t, KalmanSteadyState> ss_cache_;
  std::unordered_map<std::uint64_t, bool> ss_failed_;

  // Filter state.
  bool started_ = false;
  double last_t_s_ = 0.0;
  Eigen::VectorXd x_;
  Eigen::MatrixXd P_;
  bool switched_ = false;      // steady-state mode: warm-up done, the constant gain is in use
  std::int64_t tv_epochs_ = 0; // steady-state mode: time-varying epochs so far
  double rw_variance_ = 0.0;   // steady-state mode: accumulated random-walk variance of the error of w
  int last_used_ = 0;

  // Per-epoch workspace (allocated once).
  std::vector<int> idx_;
  Eigen::VectorXd r_;
  Eigen::MatrixXd M_, Kt_, S_, B_, C_, W_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

}  // namespace vgyro

#endif  // VGYRO_FILTERS_KALMAN_FUSER_H_
