// Internal pieces of the joint fit (fit.h; not installed). The driver FitJoint (fit_joint.cc) runs
// named steps, one file per role:
//   fit_joint_model.cc   the parametrization: layout, Cholesky maps, the Ceres cost, model states
//   fit_joint_normal.cc  the whitened GLS normal equations under the current weights
//   fit_joint_init.cc    the initial point (the paper fit projected onto the PSD cone) and scales
//   fit_joint_solve.cc   Ceres solves, the reweighting loop, the stages with extra terms, the final solve
//   fit_joint_factor.cc  the Q structure: factor model F F' + diag(D), its rank by BIC
//   fit_joint_lift.cc    the reported Q: posterior-mean lift of unresolved directions, correlation shrinkage
//   fit_joint_errors.cc  standard errors, the OLC drift and its SE, identifiability per gyro
//   fit_joint_terms.cc   the extra-term families: selection by backward elimination, their report
// Notation: g gyros, K scales, P = g(g+1)/2 pairs, per-sample units.
// phi = the linear model parameters [R entries | Q entries | 3 q_k^2/T^2 | 2 ln2/pi B_k^2] scaled by
// s (phi = s .* phin); theta = the Ceres parameters (log R diagonal or Cholesky of R, Cholesky of Q,
// extra terms with lower bound 0). In the whitening basis G (G R G' = I, G Q G' = Lambda) the
// covariance of the estimates is block diagonal over pairs, so the GLS normal equations
// H = B'B, b = B'z are accumulated pair by pair from K x K solves; Ceres then minimizes
// |Uc phin(theta) - w|^2 with H = Uc'Uc, w = Uc^-T b, which equals the whitened residual sum of
// squares up to a constant.
#ifndef VGYRO_CALIB_SRC_FIT_JOINT_INTERNAL_H_
#define VGYRO_CALIB_SRC_FIT_JOINT_INTERNAL_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <ceres/ceres.h>

#include "fit_internal.h"
#include "vgyro/calib/fit.h"
#include "vgyro/core/status.h"

namespace vgyro::joint_internal {

using calib_internal::KernelMatrices;
inline constexpr double kBiasInstabilityFactor = 0.44127120030530317;  // 2 ln2 / pi

// ---- fit_joint_model.cc: the parametrization ----

struct Layout {
  int g = 0;
  bool full_r = false;
  std::vector<int> fam;        // active extra-term families (ExtraTermFamily values), g parameters each
  double gm_tc_samples = 0.0;  // the Gauss-Markov correlation time (samples) when it is active
  int n_pairs = 0;           // g(g+1)/2
  std::vector<std::pair<int, int>> pairs;  // (i, j), i <= j, row order
  // Q = F F' + diag(D) of this rank when >= 0 (theta's Q block: F's lower trapezoid column by column,
  // rows k..g-1 of column k, then log D); < 0: Q = L L' (theta: L by rows).
  int q_rank = -1;
  bool factor() const { return q_rank >= 0; }
  bool extra() const { return !fam.empty(); }
  int n_r() const { return full_r ? n_pairs : g; }
  int n_q() const { return n_pairs; }   // Q entries in phi
  int n_tq() const { return factor() ? g * q_rank - q_rank * (q_rank - 1) / 2 + g : n_pairs; }  // Q's theta
  int n_theta() const { return n_tq() + n_r() + n_e(); }
  int n_e() const { return static_cast<int>(fam.size()) * g; }
  int n_phi() const { return n_r() + n_q() + n_e(); }
  int off_q() const { return n_r(); }
  int off_e() const { return n_r() + n_q(); }
};

Layout MakeLayout(int g, bool full_r, std::vector<int> fam = {}, double gm_tc_samples = 0.0);

// The Allan variance per unit phi of an extra-term family at cluster size m (fit.h).
double TermKernel(int fam, double m, double gm_tc_samples);

// Cholesky parameters: lower-triangular L stored by rows (a, b <= a), index a(a+1)/2 + b.
inline int TriIndex(int a, int b) { return a * (a + 1) / 2 + b; }
Eigen::MatrixXd TriToMatrix(const double* x, int g);
std::vector<double> MatrixToTri(const Eigen::MatrixXd& L);

// vech(L L') in pair order and its Jacobian d vech / d tri (n_pairs x n_pairs).
void CholeskyMap(const double* x, const Layout& lay, double* out, double* jac /* row-major, may be null */);

// The factor map: vech(F F' + diag(exp(delta))) in pair order and its Jacobian (n_pairs x n_tq,
// row-major, may be null); x = [F lower trapezoid by columns | delta] (Layout::q_rank).
void FactorMap(const double* x, const Layout& lay, double* out, double* jac);
// Index of F_ik (k <= i) in the factor block.
inline int FactorIndex(int i, int k, int g) { return k * g - k * (k - 1) / 2 + (i - k); }
// F (g x r) and D (g) of a factor block.
void FactorFromTheta(const double* x, const Layout& lay, Eigen::MatrixXd* f, Eigen::VectorXd* d);
// A factor block of rank lay.q_rank approximating q (principal-factor iterations, F rotated to
// lower-trapezoidal form with a non-negative diagonal, D floored at 1e-3 of diag q).
std::vector<double> FactorThetaFromQ(const Eigen::MatrixXd& q, const Layout& lay);

// Symmetric projection onto {eigenvalues >= floor}.
Eigen::MatrixXd ClipEigenvalues(const Eigen::MatrixXd& M, double floor);

// The Ceres residual r = Uc phin(theta) - w.
class NormalEquationCost : public ceres::CostFunction {
 public:
  NormalEquationCost(const Layout& lay, const Eigen::MatrixXd& uc, const Eigen::VectorXd& w);
  // phin and its Jacobian (n_phi x n_theta, blocks in parameter-block order).
  void Map(double const* const* params, Eigen::VectorXd* phin, Eigen::MatrixXd* dphi) const;
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override;

 private:
  Layout lay_;
  Eigen::MatrixXd uc_;
  Eigen::VectorXd w_;
};

// Current estimate in physical per-sample units.
struct ModelState {
  Eigen::MatrixXd r_d, q_d;
  Eigen::MatrixXd e;           // g x kNumExtraTermFamilies: phi of each family per gyro (0 = absent), (rad/s)^2
  double gm_tc_samples = 0.0;  // the Gauss-Markov correlation time when e.col(2) is used
};

Eigen::MatrixXd ModelMean(const ModelState& s, std::int64_t m);

// Scales phi = s .* phin.
struct Scales {
  double r = 1.0, q = 1.0;
  double e[kNumExtraTermFamilies] = {1.0, 1.0, 1.0, 1.0};
};

// Ceres parameter blocks.
struct Theta {
  std::vector<double> lq, r, e;
};

ModelState StateFromTheta(const Theta& th, const Layout& lay, const Scales& sc);
// The extra-term block of theta for a layout, from a state (families absent from the state start at 0).
std::vector<double> ThetaExtra(const ModelState& st, const Layout& lay, const Scales& sc);

// ---- fit_joint_normal.cc: the normal equations ----

struct NormalEquations {
  Eigen::MatrixXd uc;   // upper Cholesky factor of H (normalized parameters)
  Eigen::VectorXd w;
  double constant = 0.0;  // chi^2 = |Uc phin - w|^2 + constant
  bool ridge = false;
  // The unconstrained GLS solution H^-1 b (normalized parameters) and its covariance H^-1.
  Eigen::VectorXd phin_gls() const { return uc.triangularView<Eigen::Upper>().solve(w); }
  Eigen::MatrixXd h_inverse() const {
    const Eigen::MatrixXd ui =
        uc.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(uc.rows(), uc.cols()));
    return ui * ui.transpose();
  }
  // The diagonal block [off, off + size) of H^-1 alone. H^-1 = Ui Ui' with Ui = Uc^-1 upper
  // triangular, so the block is Ui(rows, off..n) Ui(rows, off..n)', and Ui's trailing block is the
  // inverse of Uc's trailing block: O((n - off)^3) instead of O(n^3) (g = 24, full R: 4-5x less).
  Eigen::MatrixXd h_inverse_block(Eigen::Index off, Eigen::Index size) const {
    const Eigen::Index t = uc.rows() - off;
    const Eigen::MatrixXd u22 = uc.bottomRightCorner(t, t);
    const Eigen::MatrixXd ui = u22.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(t, t));
    const auto rows = ui.topRows(size);
    Eigen::MatrixXd out(size, size);
    out.setZero();
    out.selfadjointView<Eigen::Lower>().rankUpdate(rows);
    return out.selfadjointView<Eigen::Lower>();
  }
};

StatusOr<NormalEquations> BuildNormalEquations(const AllanCovarianceSet& set, const KernelMatrices& km,
                                               const Layout& lay, const Scales& sc, const ModelState& state);

// ---- fit_joint_init.cc: the initial point ----

struct InitialPoint {
  ModelState st;
  Scales sc;
  Theta th;
};
// The paper fit pf projected onto the PSD cone, the parameter scales, and theta at that point.
StatusOr<InitialPoint> MakeInitialPoint(const AllanCovarianceSet& set, const JointFitOptions& options,
                                        const PaperFitResult& pf);

// ---- fit_joint_solve.cc: solves and the reweighting ----

struct SolveOutcome {
  bool ok = false;
  int iterations = 0;
  double initial_cost = 0.0, final_cost = 0.0;
  std::string message;
};

void SetupProblem(ceres::Problem* problem, const Layout& lay, Theta* th, const NormalEquations& ne);
SolveOutcome Solve(ceres::Problem* problem, int max_iterations, double chi2_tolerance = 0.0);
// The same minimizer as Solve (Ceres's Levenberg-Marquardt with Solve's options) for a layout without
// extra terms, theta updated in place; its steps solved with J's block structure (R's rows of the
// residual hold both blocks, Q's rows only Q's parameters): two Householder QRs of about half the
// flops of Ceres's DENSE_QR of the whole augmented Jacobian.
SolveOutcome SolveStructured(const NormalEquations& ne, const Layout& lay, Theta* th, int max_iterations,
                             double chi2_tolerance = 0.0);
// SolveStructured without extra terms, else Solve on a problem set up for the layout.
SolveOutcome SolveLayout(const NormalEquations& ne, const Layout& lay, Theta* th, int max_iterations,
                         double chi2_tolerance = 0.0);

// The residual is linear in phi: without extra terms, when the unconstrained GLS solution H^-1 b has
// R and Q positive definite, it is the solve's exact minimum (zero residual) and theta is its
// Cholesky factors (log diagonal for a diagonal R), with no Ceres iterations. Returns false (theta
// untouched) when it is not interior or there are extra terms (their lower bounds go to Ceres).
// theta's vectors keep their storage (a ceres::Problem may hold pointers to it).
bool InteriorGlsSolve(const NormalEquations& ne, const Layout& lay, Theta* th, SolveOutcome* so);

// What a reweighting needs besides the layout and the state.
struct ReweightContext {
  const AllanCovarianceSet& set;
  const KernelMatrices& km;
  const JointFitOptions& options;
  const Scales& sc;
};

// The reweighting loop of one layout: normal equations under the current state's weights, a capped
// Ceres solve, the next state (Q lifted for the next weights), until the model moves less than
// reweight_tolerance. A solver failure ends it with kSolverFailure in sum (not an error).
Status Reweight(const ReweightContext& c, const Layout& lay, Theta* th, ModelState* st, FitSummary* sum,
                NormalEquations* ne);

// Stage 1 (no extra terms) and, with extra_terms, the selection and stage 2 with the selected
// families (falling back to stage 1's weights, with a note, when stage 2 fails numerically).
// lay: in the layout without extra terms, out the final layout; ne: the last normal equations.
Status ReweightStages(const ReweightContext& c, Layout* lay, Theta* th, ModelState* st, FitSummary* sum,
                      NormalEquations* ne, JointFitResult* out);

// fit_joint_factor.cc: with q_structure factor | auto, the factor ranks (and the full Q) fitted under
// the full fit's final weights, the least BIC chosen (evidence in out->q_candidates and a note), and
// a chosen factor model reweighted under its own weights (lay->q_rank set). kFull: nothing.
Status SelectQStructure(const ReweightContext& c, Layout* lay, Theta* th, ModelState* st, FitSummary* sum,
                        NormalEquations* ne, JointFitResult* out);
// The largest factor rank r with (g - r)^2 >= g + r (more parameters would not be identified).
int LedermannBound(int g);

// The full solve under the final weights (the reweightings' solves are capped), chi^2 and the
// parameter counts in sum. problem: empty on entry; holds the final problem (pointers into th) on exit.
Status FinalSolve(const ReweightContext& c, const Layout& lay, Theta* th, ModelState* st, FitSummary* sum,
                  NormalEquations* ne, ceres::Problem* problem);

// One layout fitted under fixed weights (those of `weights`), started from theta th0 with the extra
// block taken from `start`; chi^2 is the whitened residual sum of squares, comparable across layouts.
struct FixedFit {
  bool ok = false;
  double chi2 = 0.0;
  Theta th;
  NormalEquations ne;
  std::string message;
};
FixedFit SolveFixed(const ReweightContext& c, const Layout& lay, const Theta& th0, const ModelState& weights,
                    const ModelState& start);

// ---- fit_joint_lift.cc: the reported Q ----

// E[x | x >= 0] for x ~ N(mu, sigma^2).
double TruncatedNormalMean(double mu, double sigma);

// The posterior mean of Q under a flat prior on the PSD cone, eigen-direction by eigen-direction:
// q_gls is the unconstrained GLS estimate with covariance cov_q (pair order), r the fitted R. In the
// basis X (X' R X = I, X' q_gls X = diag(l)) each eigenvalue l_k has standard error s_k (first order,
// d l_k = u_k' dQ u_k); it is replaced by E[l | l >= 0] under N(l_k, s_k^2). Resolved directions
// (l_k >> s_k) keep l_k; unresolved ones get about 0.8 s_k instead of 0 (a singular Q would put all
// the OLC weight on a direction whose drift the data does not show).
Eigen::MatrixXd PosteriorMeanQ(const Eigen::MatrixXd& q_gls, const Eigen::MatrixXd& cov_q, const Eigen::MatrixXd& r,
                               const Layout& lay, int* lifted);
// The unconstrained GLS estimate of Q (H^-1 b) and its covariance (pair order), physical units.
void GlsQ(const NormalEquations& ne, const Layout& lay, double q_scale, Eigen::MatrixXd* q_gls, Eigen::MatrixXd* cov_q);
// The posterior-mean Q from the unconstrained GLS solution of the normal equations.
Eigen::MatrixXd LiftedQ(const NormalEquations& ne, const Layout& lay, double q_scale, const Eigen::MatrixXd& r,
                        int* lifted);
// Shrinkage intensity of Q's correlations toward 0 (fit_joint_lift.cc).
double CorrelationShrinkage(const Eigen::MatrixXd& q, const Eigen::MatrixXd& cov_q, const Layout& lay);

// out->r_d, q_d_fit and the reported q_d (lift_unresolved, shrink_correlations), with their notes.
void ReportQ(const ReweightContext& c, const Layout& lay, const Theta& th, const ModelState& st,
             const NormalEquations& ne, JointFitResult* out);

// ---- fit_joint_errors.cc: standard errors and identifiability ----

// The condition number (smallest / largest singular value) of the map's Jacobian dphi.
double MapConditionNumber(const Eigen::MatrixXd& dphi, const Layout& lay);

// Covariance of phi (physical units; empty when not computed) and the entry standard errors of R, Q
// in out. problem: the final solve's problem (ceres::Covariance at th).
Eigen::MatrixXd StandardErrors(const ReweightContext& c, const Layout& lay, Theta* th, const NormalEquations& ne,
                               const FitSummary& sum, ceres::Problem* problem, JointFitResult* out);

// The OLC drift of out->q_d, its SE, q_d_cov and the predicted efficiency (cov_phi from StandardErrors).
void OlcDrift(const Layout& lay, const Eigen::MatrixXd& cov_phi, JointFitResult* out);

// Per gyro: Q identified (> 2 SE and the Allan variance turns up) and its upper bound, with notes.
void Identifiability(const AllanCovarianceSet& set, const PaperFitResult& pf, JointFitResult* out);

// The gyro's name in notes (set.gyro_names, else g<i>).
std::string GyroName(const AllanCovarianceSet& set, int i);

// ---- fit_joint_terms.cc: the extra-term families ----

// phi (per sample) of a family -> the SI field of ExtraNoiseTerms, and the first-order SE of it.
double TermValue(int fam, double phi, double T);
double TermStderr(int fam, double phi, double se, double T);
void SetTermField(ExtraNoiseTerms* t, int fam, double v);

// Backward elimination of the extra-term families under stage 1's weights (fit.h, extra_terms).
// Returns the layout of the selected families; fills out->term_selection, terms_upper_bound, notes.
StatusOr<Layout> SelectExtraTerms(const ReweightContext& c, const Theta& th1, const ModelState& st1,
                                  JointFitResult* out);

// Values, standard errors, support (z score) of the selected terms, the nested chi^2 test, and the
// summary note (extra_terms only).
void ReportExtraTerms(const ReweightContext& c, const Layout& lay, const Theta& th, const ModelState& st,
                      const NormalEquations& ne, const FitSummary& sum, const Eigen::MatrixXd& cov_phi,
                      JointFitResult* out);

}  // namespace vgyro::joint_internal

#endif  // VGYRO_CALIB_SRC_FIT_JOINT_INTERNAL_H_
