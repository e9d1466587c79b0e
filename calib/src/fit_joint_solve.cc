// The joint fit's solves (fit_joint_internal.h): Ceres on the normal-equation residual (or the
// interior GLS solution when it is positive definite), the reweighting loop, the stages with and
// without extra terms, and the final solve under the final weights.

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "anderson_mixing.h"
#include "fit_joint_internal.h"

namespace vgyro::joint_internal {

namespace {

// Stops the solver once a step lowers chi^2 = 2 cost + constant by less than chi2_tolerance: on the
// boundary of the PSD cone (a rank-deficient Cholesky factor) Levenberg-Marquardt converges only
// sublinearly, and changes of chi^2 far below 1 are statistically meaningless.
class Chi2Callback : public ceres::IterationCallback {
 public:
  explicit Chi2Callback(double chi2_tolerance) : tol_(chi2_tolerance) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (s.iteration > 0 && s.step_is_successful && 2.0 * std::abs(s.cost_change) < tol_) {
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  double tol_;
};

}  // namespace

void SetupProblem(ceres::Problem* problem, const Layout& lay, Theta* th, const NormalEquations& ne) {
  auto* cost = new NormalEquationCost(lay, ne.uc, ne.w);
  std::vector<double*> blocks = {th->lq.data(), th->r.data()};
  if (lay.extra()) blocks.push_back(th->e.data());
  problem->AddResidualBlock(cost, nullptr, blocks);
  if (lay.extra()) {
    for (int e = 0; e < lay.n_e(); ++e) problem->SetParameterLowerBound(th->e.data(), e, 0.0);
  }
}

SolveOutcome Solve(ceres::Problem* problem, int max_iterations, double chi2_tolerance) {
  ceres::Solver::Options opt;
  Chi2Callback callback(chi2_tolerance);
  if (chi2_tolerance > 0.0) opt.callbacks.push_back(&callback);
  opt.linear_solver_type = ceres::DENSE_QR;
  opt.num_threads = 1;
  opt.max_num_iterations = max_iterations;
  opt.function_tolerance = 1e-12;
  opt.gradient_tolerance = 1e-14;
  opt.parameter_tolerance = 1e-12;
  opt.logging_type = ceres::SILENT;
  opt.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary s;
  ceres::Solve(opt, problem, &s);
  SolveOutcome out;
  out.ok = s.IsSolutionUsable();
  out.iterations = static_cast<int>(s.iterations.size());
  out.initial_cost = s.initial_cost;
  out.final_cost = s.final_cost;
  out.message = s.message;
  return out;
}

namespace {

// Ceres's Levenberg-Marquardt as Solve runs it (TRUST_REGION, LEVENBERG_MARQUARDT, DENSE_QR, Jacobi
// scaling, default trust-region constants, Solve's tolerances and the chi^2 callback), for the layouts
// without extra terms (no bounds), with the step's linear least-squares problem
// min |J y - r|^2 + |D y|^2 solved by two smaller Householder QRs that use J's block structure:
// J = Uc dphi with Uc upper triangular and dphi block diagonal (R's entries depend on R's parameters
// only, Q's on Q's), so in phi's row order [R entries | Q entries] and theta's column order
// [Q block | R block] the rows of Q's entries have no R columns. The R columns are eliminated first
// (QR of the n_r + n_r rows that hold them), then the Q columns (QR of the remaining n_r + n_q + n_tq
// rows): about half the flops of the QR of the whole (n + n) x n augmented matrix.
constexpr double kLmInitialRadius = 1e4;
constexpr double kLmMaxRadius = 1e16;
constexpr double kLmMinRadius = 1e-32;
constexpr double kLmMinDiagonal = 1e-6;
constexpr double kLmMaxDiagonal = 1e32;
constexpr double kLmMinRelativeDecrease = 1e-3;
constexpr int kLmMaxConsecutiveInvalidSteps = 5;
constexpr double kFunctionTolerance = 1e-12;
constexpr double kGradientTolerance = 1e-14;
constexpr double kParameterTolerance = 1e-12;

class StructuredLm {
 public:
  StructuredLm(const NormalEquations& ne, const Layout& lay)
      : cost_(lay, ne.uc, ne.w), uc_(ne.uc), w_ref_(ne.w), nq_(lay.n_tq()), nr_(lay.n_r()), n_(lay.n_phi()) {}

  // r and J (unscaled, columns [Q block | R block], as NormalEquationCost::Evaluate forms it) at x;
  // false when not finite. The workspaces are kept (large blocks: no allocation per iteration).
  bool Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* r, Eigen::MatrixXd* jac) {
    const double* p[2] = {x.data(), x.data() + nq_};
    r->resize(n_);
    if (jac == nullptr) return cost_.Evaluate(p, r->data(), nullptr) && r->allFinite();
    cost_.Map(p, &phin_, &dphi_);
    if (!phin_.allFinite()) return false;
    *r = uc_ * phin_ - cost_w();
    jac->setZero(n_, dphi_.cols());
    for (Eigen::Index t = 0; t < dphi_.cols(); ++t) {
      for (Eigen::Index q = 0; q < dphi_.rows(); ++q) {
        const double v = dphi_(q, t);
        if (v != 0.0) jac->col(t) += v * uc_.col(q);
      }
    }
    return r->allFinite() && jac->allFinite();
  }

  // y = argmin |J y - r|^2 + |diag(d) y|^2 (J scaled); false when not finite.
  bool StepSolve(const Eigen::MatrixXd& J, const Eigen::VectorXd& r, const Eigen::VectorXd& d, Eigen::VectorXd* y) {
    const Eigen::Index a = nr_;        // rows of R's entries
    const Eigen::Index b = n_ - nr_;   // rows of Q's entries
    // 1. The R columns: rows [R entries; D_r].
    m1_.setZero(2 * a, nr_);
    m1_.topRows(a) = J.block(0, nq_, a, nr_);
    m1_.bottomRows(nr_).diagonal() = d.tail(nr_);
    qr1_.compute(m1_);
    // Q1' applied to the Q columns and the right-hand side of those rows.
    z_.setZero(2 * a, nq_ + 1);
    z_.block(0, 0, a, nq_) = J.block(0, 0, a, nq_);
    z_.block(0, nq_, a, 1) = r.head(a);
    z_.applyOnTheLeft(qr1_.householderQ().adjoint());
    // 2. The Q columns: rows [what step 1 leaves; Q entries; D_q].
    m2_.setZero(a + b + nq_, nq_);
    rhs2_.setZero(a + b + nq_);
    m2_.topRows(a) = z_.block(nr_, 0, a, nq_);
    rhs2_.head(a) = z_.block(nr_, nq_, a, 1);
    m2_.middleRows(a, b) = J.block(a, 0, b, nq_);
    rhs2_.segment(a, b) = r.tail(b);
    m2_.bottomRows(nq_).diagonal() = d.head(nq_);
    qr2_.compute(m2_);
    y->resize(nq_ + nr_);
    y->head(nq_) = qr2_.solve(rhs2_);
    // 3. Back substitution for the R columns.
    const Eigen::VectorXd t = z_.block(0, nq_, nr_, 1) - z_.block(0, 0, nr_, nq_) * y->head(nq_);
    y->tail(nr_) = qr1_.matrixQR().topRows(nr_).triangularView<Eigen::Upper>().solve(t);
    return y->allFinite();
  }

 private:
  const Eigen::VectorXd& cost_w() const { return w_ref_; }
  NormalEquationCost cost_;
  const Eigen::MatrixXd& uc_;
  const Eigen::VectorXd& w_ref_;
  Eigen::Index nq_, nr_, n_;
  Eigen::VectorXd phin_, rhs2_;
  Eigen::MatrixXd dphi_, m1_, z_, m2_;
  Eigen::HouseholderQR<Eigen::MatrixXd> qr1_, qr2_;
};

}  // namespace

SolveOutcome SolveStructured(const NormalEquations& ne, const Layout& lay, Theta* th, int max_iterations,
                             double chi2_tolerance) {
  SolveOutcome out;
  StructuredLm lm(ne, lay);
  const Eigen::Index nq = lay.n_tq(), nr = lay.n_r(), np = nq + nr;
  Eigen::VectorXd x(np);
  for (Eigen::Index i = 0; i < nq; ++i) x(i) = th->lq[static_cast<size_t>(i)];
  for (Eigen::Index i = 0; i < nr; ++i) x(nq + i) = th->r[static_cast<size_t>(i)];
  Eigen::VectorXd r, r_new, y, diag;
  Eigen::MatrixXd J;
  if (!lm.Evaluate(x, &r, &J)) {
    out.message = "Residual and Jacobian evaluation failed";
    return out;
  }
  double cost = 0.5 * r.squaredNorm();
  out.initial_cost = cost;
  out.final_cost = cost;
  Eigen::VectorXd gradient = J.transpose() * r;
  const Eigen::VectorXd scale = (1.0 / (1.0 + J.colwise().norm().array())).matrix().transpose();
  J.array().rowwise() *= scale.transpose().array();
  auto write_back = [&] {
    for (Eigen::Index i = 0; i < nq; ++i) th->lq[static_cast<size_t>(i)] = x(i);
    for (Eigen::Index i = 0; i < nr; ++i) th->r[static_cast<size_t>(i)] = x(nq + i);
  };
  out.ok = true;
  out.iterations = 1;  // iteration 0, as Ceres counts
  if (gradient.lpNorm<Eigen::Infinity>() <= kGradientTolerance) {
    out.message = "Gradient tolerance reached";
    return out;
  }
  double radius = kLmInitialRadius, decrease_factor = 2.0;
  bool reuse_diagonal = false;
  int invalid = 0;
  for (int iteration = 1;; ++iteration) {
    if (iteration > max_iterations) {
      out.message = "Maximum number of iterations reached";
      break;
    }
    if (!reuse_diagonal) {
      diag = J.colwise().squaredNorm().transpose();
      diag = diag.cwiseMax(kLmMinDiagonal).cwiseMin(kLmMaxDiagonal);
    }
    const Eigen::VectorXd d = (diag / radius).cwiseSqrt();
    bool valid = lm.StepSolve(J, r, d, &y);
    double model_cost_change = 0.0;
    Eigen::VectorXd step;
    if (valid) {
      step = -y;
      const Eigen::VectorXd model_residuals = J * step;
      model_cost_change = -model_residuals.dot(r + model_residuals / 2.0);
      valid = model_cost_change > 0.0;
    }
    bool successful = false;
    double cost_change = 0.0;
    if (!valid) {
      if (++invalid >= kLmMaxConsecutiveInvalidSteps) {
        out.ok = false;
        out.message = "Number of consecutive invalid steps more than the limit";
        write_back();
        return out;
      }
      radius /= decrease_factor;
      decrease_factor *= 2.0;
      reuse_diagonal = true;
    } else {
      invalid = 0;
      const Eigen::VectorXd delta = step.cwiseProduct(scale);
      const Eigen::VectorXd x_new = x + delta;
      double new_cost = std::numeric_limits<double>::max();
      if (lm.Evaluate(x_new, &r_new, nullptr)) new_cost = 0.5 * r_new.squaredNorm();
      if (delta.norm() <= kParameterTolerance * (x.norm() + kParameterTolerance)) {
        out.message = "Parameter tolerance reached";
        break;
      }
      cost_change = cost - new_cost;
      if (std::abs(cost_change) <= kFunctionTolerance * cost) {
        out.message = "Function tolerance reached";
        break;
      }
      const double relative_decrease = new_cost >= std::numeric_limits<double>::max()
                                           ? std::numeric_limits<double>::lowest()
                                           : cost_change / model_cost_change;
      successful = relative_decrease > kLmMinRelativeDecrease;
      if (successful) {
        x = x_new;
        if (!lm.Evaluate(x, &r, &J)) {
          out.ok = false;
          out.message = "Residual and Jacobian evaluation failed";
          write_back();
          return out;
        }
        cost = 0.5 * r.squaredNorm();
        gradient = J.transpose() * r;
        J.array().rowwise() *= scale.transpose().array();
        radius = std::min(kLmMaxRadius,
                          radius / std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * relative_decrease - 1.0, 3)));
        decrease_factor = 2.0;
        reuse_diagonal = false;
      } else {
        radius /= decrease_factor;
        decrease_factor *= 2.0;
        reuse_diagonal = true;
      }
    }
    ++out.iterations;
    if (chi2_tolerance > 0.0 && successful && 2.0 * std::abs(cost_change) < chi2_tolerance) {
      out.message = "User callback returned SOLVER_TERMINATE_SUCCESSFULLY";
      break;
    }
    if (successful && gradient.lpNorm<Eigen::Infinity>() <= kGradientTolerance) {
      out.message = "Gradient tolerance reached";
      break;
    }
    if (radius < kLmMinRadius) {
      out.message = "Minimum trust region radius reached";
      break;
    }
  }
  write_back();
  out.final_cost = cost;
  return out;
}

SolveOutcome SolveLayout(const NormalEquations& ne, const Layout& lay, Theta* th, int max_iterations,
                         double chi2_tolerance) {
  if (!lay.extra()) return SolveStructured(ne, lay, th, max_iterations, chi2_tolerance);
  ceres::Problem problem;
  SetupProblem(&problem, lay, th, ne);
  return Solve(&problem, max_iterations, chi2_tolerance);
}

bool InteriorGlsSolve(const NormalEquations& ne, const Layout& lay, Theta* th, SolveOutcome* so) {
  if (lay.extra() || lay.factor()) return false;
  const int g = lay.g;
  const Eigen::VectorXd phin = ne.phin_gls();
  if (!phin.allFinite()) return false;
  auto sym = [&](int off) {
    Eigen::MatrixXd m(g, g);
    for (int p = 0; p < lay.n_pairs; ++p) {
      const int i = lay.pairs[p].first, j = lay.pairs[p].second;
      m(i, j) = m(j, i) = phin(off + p);
    }
    return m;
  };
  Eigen::LLT<Eigen::MatrixXd> lq(sym(lay.off_q()));
  if (lq.info() != Eigen::Success) return false;
  std::vector<double> lr;
  if (lay.full_r) {
    Eigen::LLT<Eigen::MatrixXd> llr(sym(0));
    if (llr.info() != Eigen::Success) return false;
    lr = MatrixToTri(llr.matrixL());
  } else {
    for (int i = 0; i < g; ++i) {
      if (!(phin(i) > 0.0)) return false;
      lr.push_back(std::log(phin(i)));
    }
  }
  const std::vector<double> tq = MatrixToTri(lq.matrixL());
  if (tq.size() != th->lq.size() || lr.size() != th->r.size()) return false;
  NormalEquationCost cost(lay, ne.uc, ne.w);
  auto eval = [&](const double* q, const double* r) {
    const double* b[2] = {q, r};
    Eigen::VectorXd res(lay.n_phi());
    return cost.Evaluate(b, res.data(), nullptr) ? 0.5 * res.squaredNorm() : std::numeric_limits<double>::quiet_NaN();
  };
  const double final_cost = eval(tq.data(), lr.data());
  if (!std::isfinite(final_cost)) return false;
  so->initial_cost = eval(th->lq.data(), th->r.data());
  so->final_cost = final_cost;
  std::copy(tq.begin(), tq.end(), th->lq.begin());
  std::copy(lr.begin(), lr.end(), th->r.begin());
  so->ok = true;
  so->iterations = 0;
  so->message = "interior GLS solution";
  return true;
}

namespace {

double RelativeChange(const AllanCovarianceSet& set, const ModelState& a, const ModelState& b) {
  double worst = 0.0;
  for (std::int64_t m : set.m) {
    const Eigen::MatrixXd ma = ModelMean(a, m), mb = ModelMean(b, m);
    worst = std::max(worst, (mb - ma).norm() / std::max(ma.norm(), 1e-300));
  }
  return worst;
}

// The reweighting state as one vector for AndersonMixing: the upper triangles of Q_d and R_d and the
// extra-term levels, each divided by its scale (Scales) so that the entries are O(1).
Eigen::VectorXd PackState(const ModelState& s, const Scales& sc) {
  const Eigen::Index g = s.q_d.rows();
  Eigen::VectorXd v(g * (g + 1) + s.e.size());
  Eigen::Index k = 0;
  for (Eigen::Index j = 0; j < g; ++j) {
    for (Eigen::Index i = 0; i <= j; ++i) v(k++) = s.q_d(i, j) / sc.q;
  }
  for (Eigen::Index j = 0; j < g; ++j) {
    for (Eigen::Index i = 0; i <= j; ++i) v(k++) = s.r_d(i, j) / sc.r;
  }
  for (Eigen::Index j = 0; j < s.e.cols(); ++j) {
    for (Eigen::Index i = 0; i < s.e.rows(); ++i) v(k++) = s.e(i, j) / sc.e[j];
  }
  return v;
}

// The inverse of PackState into `like`'s shapes; false when the state is not admissible: R_d or Q_d not
// positive definite (Q_d positive semidefinite when not lifted), a term level negative or a term that is
// absent in `like` present.
bool UnpackState(const Eigen::VectorXd& v, const Scales& sc, bool q_definite, const ModelState& like,
                 ModelState* out) {
  if (!v.allFinite()) return false;
  *out = like;
  const Eigen::Index g = like.q_d.rows();
  Eigen::Index k = 0;
  for (Eigen::Index j = 0; j < g; ++j) {
    for (Eigen::Index i = 0; i <= j; ++i) out->q_d(i, j) = out->q_d(j, i) = v(k++) * sc.q;
  }
  for (Eigen::Index j = 0; j < g; ++j) {
    for (Eigen::Index i = 0; i <= j; ++i) out->r_d(i, j) = out->r_d(j, i) = v(k++) * sc.r;
  }
  for (Eigen::Index j = 0; j < like.e.cols(); ++j) {
    for (Eigen::Index i = 0; i < like.e.rows(); ++i) {
      const double e = v(k++) * sc.e[j];
      if (like.e(i, j) == 0.0) continue;
      if (!(e > 0.0)) return false;
      out->e(i, j) = e;
    }
  }
  if (Eigen::LLT<Eigen::MatrixXd>(out->r_d).info() != Eigen::Success) return false;
  if (q_definite) return Eigen::LLT<Eigen::MatrixXd>(out->q_d).info() == Eigen::Success;
  const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(out->q_d, Eigen::EigenvaluesOnly).eigenvalues();
  return ev(0) >= -1e-12 * std::max(std::abs(ev(g - 1)), 1e-300);
}

}  // namespace

Status Reweight(const ReweightContext& c, const Layout& lay, Theta* th, ModelState* st, FitSummary* sum,
                NormalEquations* ne) {
  const JointFitOptions& options = c.options;
  sum->termination = FitTermination::kMaxReweightings;
  double previous_change = std::numeric_limits<double>::infinity();
  AndersonMixing mixing(options.reweighting_acceleration_memory);
  for (int it = 0; it < options.max_reweightings; ++it) {
    VGYRO_ASSIGN_OR_RETURN(*ne, BuildNormalEquations(c.set, c.km, lay, c.sc, *st));
    SolveOutcome so;
    if (!InteriorGlsSolve(*ne, lay, th, &so)) {
      so = SolveLayout(*ne, lay, th, std::min(options.max_solver_iterations, options.reweighting_solver_iterations),
                       options.chi2_tolerance);
    }
    ++sum->reweightings;
    sum->solver_iterations += so.iterations;
    sum->initial_cost = so.initial_cost;
    sum->final_cost = so.final_cost;
    if (!so.ok) {
      sum->termination = FitTermination::kSolverFailure;
      sum->message = so.message;
      return OkStatus();
    }
    ModelState next = StateFromTheta(*th, lay, c.sc);
    const bool lift = options.lift_unresolved && options.lifted_weights && !lay.factor();
    Eigen::MatrixXd ql;
    if (lift) {
      // The next reweighting's weights use the lifted Q (positive definite, consistent with what the
      // data resolves).
      int lifted = 0;
      ql = LiftedQ(*ne, lay, c.sc.q, next.r_d, &lifted);
      next.q_d = ql;
    }
    if (!next.r_d.allFinite() || !next.q_d.allFinite() || (next.e.size() > 0 && !next.e.allFinite())) {
      return FailedPreconditionError("the reweighting reached a degenerate (non-finite) state");
    }
    // The next state: `next` is one step of the fixed-point map (weights -> GLS solution, Q lifted).
    // It converges linearly, slowly where Q is unresolved (0.77-0.88 per damped step on real and
    // factor-structured arrays), so the step is Anderson-accelerated (anderson_mixing.h) when the
    // proposal keeps R, Q and the terms admissible. Otherwise (the first two steps, after a restart or an
    // inadmissible proposal) the step is damped as before the acceleration: the lifted Q (and the extra
    // terms) averaged with the previous state so that the iteration cannot cycle; without extra terms
    // after the first step, with them only when the undamped step does not contract (its change is not
    // below 0.9 of the previous one: damping always made the iteration with terms converge at ~0.7 per
    // step and stop at max_reweightings; undamped it converged in ~10).
    bool extrapolated = false;
    const Eigen::VectorXd proposal = mixing.Propose(PackState(*st, c.sc), PackState(next, c.sc), &extrapolated);
    ModelState accelerated;
    if (extrapolated && UnpackState(proposal, c.sc, lift, next, &accelerated)) {
      next = std::move(accelerated);
    } else {
      if (extrapolated) mixing.Restart();
      const double d = options.lifted_weights_damping;
      const bool damp = it > 0 && (!lay.extra() || !(RelativeChange(c.set, *st, next) < 0.9 * previous_change));
      if (lift && damp) next.q_d = d * st->q_d + (1.0 - d) * ql;
      if (lay.extra() && damp && next.e.rows() == st->e.rows() && next.e.cols() == st->e.cols()) {
        next.e = d * st->e + (1.0 - d) * next.e;
      }
    }
    sum->last_relative_change = RelativeChange(c.set, *st, next);
    previous_change = sum->last_relative_change;
    *st = next;
    if (sum->last_relative_change < options.reweight_tolerance) {
      sum->termination = FitTermination::kConverged;
      break;
    }
  }
  return OkStatus();
}


FixedFit SolveFixed(const ReweightContext& c, const Layout& lay, const Theta& th0, const ModelState& weights,
                    const ModelState& start) {
  FixedFit r;
  auto ne = BuildNormalEquations(c.set, c.km, lay, c.sc, weights);
  if (!ne.ok()) {
    r.message = ne.status().message();
    return r;
  }
  r.ne = std::move(*ne);
  r.th = th0;
  r.th.e = ThetaExtra(start, lay, c.sc);
  const SolveOutcome so = SolveLayout(r.ne, lay, &r.th, c.options.max_solver_iterations, c.options.chi2_tolerance);
  if (!so.ok || !std::isfinite(so.final_cost)) {
    r.message = so.message;
    return r;
  }
  r.ok = true;
  r.chi2 = 2.0 * so.final_cost + r.ne.constant;
  return r;
}

Status ReweightStages(const ReweightContext& c, Layout* lay_io, Theta* th_io, ModelState* st_io, FitSummary* sum_io,
                      NormalEquations* ne_io, JointFitResult* out_io) {
  const JointFitOptions& options = c.options;
  const Scales& sc = c.sc;
  const ReweightContext& ctx = c;
  Layout& lay = *lay_io;
  Theta& th = *th_io;
  ModelState& st = *st_io;
  FitSummary& sum = *sum_io;
  NormalEquations& ne = *ne_io;
  JointFitResult& out = *out_io;
  VGYRO_RETURN_IF_ERROR(Reweight(ctx, lay, &th, &st, &sum, &ne));
  if (options.extra_terms && sum.termination != FitTermination::kSolverFailure) {
    VGYRO_ASSIGN_OR_RETURN(lay, SelectExtraTerms(ctx, th, st, &out));
    if (lay.extra()) {
      // A numerical failure while reweighting with the extra terms (e.g. a term trading places with R
      // until R is singular) falls back to stage 1's weights, with a note, instead of an error.
      const Theta th1 = th;
      const ModelState st1 = st;
      const FitSummary sum1 = sum;
      const NormalEquations ne1 = ne;
      th.e = ThetaExtra(st, lay, sc);
      const Status s2 = Reweight(ctx, lay, &th, &st, &sum, &ne);
      if (!s2.ok() || sum.termination == FitTermination::kSolverFailure) {
        const std::string why = s2.ok() ? sum.message : s2.message();
        // Keep the selected terms, fitted by the final solve under the weights of the fit without them
        // (as in the selection), without reweighting.
        th = th1;
        st = st1;
        sum = sum1;
        ne = ne1;
        th.e = ThetaExtra(st, lay, sc);
        out.notes.push_back("extra terms: the reweighting with the selected terms failed numerically (" + why +
                            "); they are fitted under the weights of the fit without them (one solve, no reweighting)");
      }
    }
  }
  if (ne.ridge) out.notes.push_back("the fit's design is nearly rank deficient: a tiny ridge was used");
  return OkStatus();
}

Status FinalSolve(const ReweightContext& c, const Layout& lay, Theta* th_io, ModelState* st_io, FitSummary* sum_io,
                  NormalEquations* ne_io, ceres::Problem* problem_io) {
  const AllanCovarianceSet& set = c.set;
  const JointFitOptions& options = c.options;
  const Scales& sc = c.sc;
  Theta& th = *th_io;
  ModelState& st = *st_io;
  FitSummary& sum = *sum_io;
  NormalEquations& ne = *ne_io;
  ceres::Problem& problem = *problem_io;
  VGYRO_ASSIGN_OR_RETURN(ne, BuildNormalEquations(set, c.km, lay, sc, st));
  SetupProblem(&problem, lay, &th, ne);
  if (sum.termination != FitTermination::kSolverFailure) {
    // The full solve under the final weights (the reweightings' solves are capped).
    SolveOutcome so;
    if (!InteriorGlsSolve(ne, lay, &th, &so)) {
      so = lay.extra() ? Solve(&problem, options.max_solver_iterations, options.chi2_tolerance)
                       : SolveStructured(ne, lay, &th, options.max_solver_iterations, options.chi2_tolerance);
    }
    sum.solver_iterations += so.iterations;
    sum.initial_cost = so.initial_cost;
    if (!so.ok) {
      sum.termination = FitTermination::kSolverFailure;
      sum.message = so.message;
    } else {
      const ModelState fin = StateFromTheta(th, lay, sc);
      st.r_d = fin.r_d;
      st.e = fin.e;
      st.gm_tc_samples = fin.gm_tc_samples;
    }
  }
  {
    ceres::Problem::EvaluateOptions eo;
    double cost = 0.0;
    problem.Evaluate(eo, &cost, nullptr, nullptr, nullptr);
    sum.final_cost = cost;
    sum.chi2 = 2.0 * cost + ne.constant;
  }
  const int P = lay.n_pairs;
  sum.num_residuals = P * static_cast<int>(set.m.size());
  // The profiled Gauss-Markov correlation time is one more parameter.
  sum.num_parameters = lay.n_theta() + (std::find(lay.fam.begin(), lay.fam.end(), 2) != lay.fam.end() ? 1 : 0);
  const int dof = std::max(1, sum.num_residuals - sum.num_parameters);
  sum.chi2_per_dof = sum.chi2 / dof;
  return OkStatus();
}

}  // namespace vgyro::joint_internal
