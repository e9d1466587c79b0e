// vgyro/filters/static_fuser.h: static linear combiners y_v = c'y with 1'c = 1 (MATH.md §6).
//
//   average   (Method 1)  c = 1/g
//   diagonal  (Method 2)  c_i = (1/Q_ii) / sum_j (1/Q_jj)                 (Eq. 43 with diag(Q))
//   olc       (Method 3)  c = Q^-1 1 / (1'Q^-1 1)                          (Eq. 43, LDLT solve)
//   olc-pinv  (Eq. 54)    c = Q^+ 1 / (1'Q^+ 1), Q^+ the truncated pseudo-inverse without the
//                         pinv_drop smallest singular values (Q is symmetric: eigenvalues by |lambda|)
//   olc-reg               c = Q_l^-1 1 / (1'Q_l^-1 1), Q_l = Q + lambda tr(Q)/g I: ridge shrinkage of Q
//                         toward a scaled identity, i.e. of c toward the average. Unlike Eq. 54 it keeps
//                         the low-drift directions; lambda = 0 is OLC, lambda -> inf the average.
//   olc-tau               c = A^-1 1 / (1'A^-1 1), A = A(target_tau_s) the model's Allan covariance at the
//                         target averaging time (target_tau_weights.h): the least Allan variance c'A c at
//                         that tau. tau -> inf is OLC. For a subset, A_SS (the extra terms are diagonal).
// The output's noise: ARW PSD c'Rc (rad^2/s), RRW PSD c'Qc (rad^2/s^3), always with the model's full
// R and Q (the weights of olc-pinv / olc-reg are not optimal for it, which is the point of reporting it).
// A subset S of available gyros gets the same rule applied to Q_SS (average: plain mean of S).
//
// Example:
//   auto c = vgyro::StaticCombinerWeights(vgyro::FuserKind::kOlc, model.Q_rad2_per_s3(), {});  // sum 1
//   double drift = c->dot(model.Q_rad2_per_s3() * *c);                                          // c'Qc
#ifndef VGYRO_FILTERS_STATIC_FUSER_H_
#define VGYRO_FILTERS_STATIC_FUSER_H_

#include <cstdint>
#include <memory>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "vgyro/filters/fuser.h"

namespace vgyro {

// Weights (sum 1) of a static combiner for a symmetric drift matrix Q (any units). kind must be a static
// kind; for kOlcTau the matrix is the Allan covariance A(tau) instead of Q. kFailedPrecondition when Q is singular / indefinite for that rule (olc: a zero or negative LDLT pivot, or 1'Q^-1 1 <= 0).
StatusOr<Eigen::VectorXd> StaticCombinerWeights(FuserKind kind, const Eigen::MatrixXd& Q, const FuserOptions& options);

class StaticFuser final : public Fuser {
 public:
  static StatusOr<std::unique_ptr<StaticFuser>> Create(const FuserOptions& options, const ArrayNoiseModel& model);

  // Weights over all g gyros (zero outside mask) used when exactly the gyros in mask are available.
  StatusOr<Eigen::VectorXd> SubsetWeights(std::uint64_t mask);
  std::string Describe() const override;

 private:
  struct Combination {
    std::vector<int> gyros;          // used gyros, ascending
    Eigen::VectorXd c;               // their weights (compact, sum 1)
    double white_var = 0.0;          // c'(R/T + P_b0)c, (rad/s)^2
    double drift_psd = 0.0;          // c'Qc, rad^2/s^3
    double arw_psd = 0.0;            // c'Rc, rad^2/s
    FuseStatus status = FuseStatus::kAllGyros;
    std::uint64_t mask = 0;
  };

  StaticFuser(const FuserOptions& options, const ArrayNoiseModel& model) : Fuser(options, model) {}
  // Weights for a subset; fall back to the plain average (kFallback) when the rule is undefined there.
  Combination MakeCombination(std::uint64_t mask) const;
  const Combination& Lookup(std::uint64_t mask);

  FuseResult DoUpdate(double t_s, const double* rates, std::uint64_t mask) override;
  void DoUpdateBatch(const TimeAxis& time, const Eigen::Ref<const Eigen::MatrixXd>& rates, bool all_finite,
                     FuseBatch* out) override;
  void DoReset() override;
  StatusOr<PredictedNoise> DoPredictedForSubset(std::uint64_t mask) override;

  Combination full_;
  Eigen::MatrixXd allan_cov_;  // olc-tau: A(target_tau_s) of the model, (rad/s)^2
  std::unordered_map<std::uint64_t, Combination> cache_;
  bool started_ = false;
  double t0_s_ = 0.0;
};

}  // namespace vgyro

#endif  // VGYRO_FILTERS_STATIC_FUSER_H_
