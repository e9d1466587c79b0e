// vgyro/filters/imu_fdi.h: fault detection and isolation for redundant gyro arrays (issue 18).
//
// Parity space: P ((m - r) x m, orthonormal rows) with P H = 0, so p = P y = P b + P v does not see the
// rate. For the single-axis array (H = 1, r = 1) p is an orthonormal transform of y - 1 w_hat with w_hat the
// plain mean: the same test.
//
// Whitening (the choice, see docs/fusion.md "Fault detection"): the gyro biases drift, so p is not
// stationary and whitening it by P R_d P' alone would make the false-alarm rate grow with time. The parity
// bias beta = P b is a random walk (per-epoch covariance P Q_d P'), observed as p = beta + e with
// e ~ N(0, P R_d P'): a steady-state Kalman filter on beta (closed form, as the fusers') tracks it, and its
// innovations nu_k are white with known covariances S_k under the no-fault hypothesis. The filter starts
// time-varying from the first epoch (prior covariance P R_d P' on beta = the first p) and switches to the
// closed-form steady state once its prior covariance has converged to it (relative 1e-6); an unknown
// initial bias would otherwise be a coherent offset in every window.
// Detection: the sum of the last L innovations, s, and chi2_k = s'C^-1 s, C = sum of their S_i (= L S in
// steady state), ~ chi^2(m - r) without a
// fault; alarm when chi2_k > the (1 - alpha) quantile, alpha = false_alarm_per_epoch (each epoch's test has
// that false-alarm probability; tests of neighbouring epochs are correlated for L > 1).
// Isolation (generalized likelihood ratio): a fault f on gyro j adds f P e_j to p; over the window
// s ~ N(L f a_j, C), a_j = P e_j, and the GLR of "gyro j" is (a_j'C^-1 s)^2 / (a_j'C^-1 a_j). The gyro
// with the largest GLR is isolated when its signature is not collinear with another gyro's (m - r >= 2).
// While an alarm is raised the bias tracker is frozen (a fault is not learned as drift).
//
// Example:
//   auto fdi = vgyro::ParityFdi::Create(model, H, {});
//   auto r = fdi->Update(y);       // r->alarm, r->isolated_gyro (-1 if none), r->statistic, r->threshold
#ifndef VGYRO_FILTERS_IMU_FDI_H_
#define VGYRO_FILTERS_IMU_FDI_H_

#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {

// Upper quantile of chi^2 with dof degrees of freedom: x with P(X > x) = alpha (0 < alpha < 1).
double ChiSquareUpperQuantile(int dof, double alpha);
// P(X > x) for X ~ chi^2(dof).
double ChiSquareSurvival(int dof, double x);

struct FdiOptions {
  double false_alarm_per_epoch = 1e-6;
  int window_epochs = 16;          // L
  bool track_bias = true;          // false: whiten with P R_d P' only (for short records without drift)
  Status Validate() const;
};

struct FdiResult {
  double statistic = 0.0;          // chi2 of the window
  double threshold = 0.0;
  bool alarm = false;
  int isolated_gyro = -1;          // -1: no alarm, or the fault cannot be isolated (m - r < 2, collinear signatures)
  Eigen::VectorXd glr;             // per gyro
};

class ParityFdi {
 public:
  static StatusOr<ParityFdi> Create(const ArrayNoiseModel& model, const Eigen::MatrixXd& H, const FdiOptions& options);
  // One epoch with every gyro present (size m, finite).
  StatusOr<FdiResult> Update(const Eigen::Ref<const Eigen::VectorXd>& y);
  void Reset();

  const Eigen::MatrixXd& parity() const { return P_; }                  // (m - r) x m
  const Eigen::MatrixXd& innovation_covariance() const { return S_; }   // steady-state S
  int dof() const { return static_cast<int>(P_.rows()); }
  double threshold() const { return threshold_; }
  bool can_isolate() const { return can_isolate_; }

 private:
  ParityFdi() = default;
  FdiOptions options_;
  Eigen::MatrixXd P_, K_, S_, Rp_, Qp_, Pss_;   // steady state: gain, innovation and prior covariances
  Eigen::MatrixXd window_;               // (m - r) x L ring buffer of innovations
  std::vector<Eigen::MatrixXd> window_S_;   // their covariances (time-varying phase)
  Eigen::MatrixXd sum_S_, Pprior_;
  Eigen::VectorXd sum_, beta_;
  // Initialized from an empty matrix: a default-constructed LLT leaves its info field unset, and copying
  // the detector (StatusOr) would read it (UBSan).
  Eigen::LLT<Eigen::MatrixXd> c_llt_{Eigen::MatrixXd()}, steady_llt_{Eigen::MatrixXd()};   // steady_llt_: of L S (full window in steady state)
  Eigen::MatrixXd steady_CinvA_;                      // (L S)^-1 P
  Eigen::VectorXd steady_anorm_;                      // a_j' (L S)^-1 a_j
  std::vector<bool> window_steady_;                   // entry pushed in the steady phase
  int steady_in_window_ = 0;
  bool steady_ = false;
  int head_ = 0, filled_ = 0;
  bool started_ = false, can_isolate_ = false;
  double threshold_ = 0.0;
};

}  // namespace vgyro

#endif  // VGYRO_FILTERS_IMU_FDI_H_
