// Anderson acceleration (type II) of a fixed-point iteration x <- G(x), for the joint fit's reweighting.
//
// The reweighting map (weights from the current model, a GLS solve, the next model) converges only
// linearly, at a rate that approaches 1 when the record leaves directions of Q unresolved (measured
// 0.77-0.88 per reweighting on real and factor-structured arrays, so 20 reweightings stopped 1e-3 away
// from the fixed point). Anderson acceleration extrapolates from the last few steps: with f_i = G(x_i) - x_i,
// dF = [f_{i+1} - f_i], dG = [G(x_{i+1}) - G(x_i)] over the history, gamma = argmin |f_k - dF gamma|
// (least squares, rank-revealing), the proposal is G(x_k) - dG gamma. The caller checks that the proposal
// is admissible (e.g. positive definite) and uses G(x_k) otherwise. The history restarts when the
// residual |f| grows, or when gamma is so large that the least-squares problem is ill-conditioned.
// Vectors are compared in whatever scaling the caller packs them in: pack them so that entries are O(1).
#ifndef VGYRO_CALIB_SRC_ANDERSON_MIXING_H_
#define VGYRO_CALIB_SRC_ANDERSON_MIXING_H_

#include <deque>

#include <Eigen/Core>

namespace vgyro::joint_internal {

class AndersonMixing {
 public:
  explicit AndersonMixing(int memory) : memory_(memory) {}

  // One step from x_k and g_k = G(x_k) (same size every call): returns the proposal for x_{k+1}, and
  // *extrapolated = false when it is g_k itself (fewer than two steps in the history, after a restart).
  Eigen::VectorXd Propose(const Eigen::VectorXd& x, const Eigen::VectorXd& g, bool* extrapolated);

  // Forget the history (after a proposal was rejected).
  void Restart() {
    x_.clear();
    g_.clear();
  }

 private:
  int memory_;
  std::deque<Eigen::VectorXd> x_, g_;
};

}  // namespace vgyro::joint_internal

#endif  // VGYRO_CALIB_SRC_ANDERSON_MIXING_H_
