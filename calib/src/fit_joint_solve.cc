// The joint fit's solves (fit_joint_internal.h): Ceres on the normal-equation residual (or the
// interior GLS solution when it is positive definite), the reweighting loop, the stages with and
// without extra terms, and the final solve under the final weights.

#include <algorithm>
#include <cmath>
#include <limits>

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

}  // namespace

Status Reweight(const ReweightContext& c, const Layout& lay, Theta* th, ModelState* st, FitSummary* sum,
                NormalEquations* ne) {
  const JointFitOptions& options = c.options;
  sum->termination = FitTermination::kMaxReweightings;
  double previous_change = std::numeric_limits<double>::infinity();
  for (int it = 0; it < options.max_reweightings; ++it) {
    VGYRO_ASSIGN_OR_RETURN(*ne, BuildNormalEquations(c.set, c.km, lay, c.sc, *st));
    SolveOutcome so;
    if (!InteriorGlsSolve(*ne, lay, th, &so)) {
      ceres::Problem problem;
      SetupProblem(&problem, lay, th, *ne);
      so = Solve(&problem, std::min(options.max_solver_iterations, options.reweighting_solver_iterations),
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
      // data resolves), averaged with the previous state so that the iteration cannot cycle.
      int lifted = 0;
      ql = LiftedQ(*ne, lay, c.sc.q, next.r_d, &lifted);
      next.q_d = ql;
    }
    // Damping (Q lifted, and the extra terms, which set the weights' levels in BuildNormalEquations).
    // Without extra terms: always after the first reweighting. With them: only when the undamped step
    // does not contract (its change is not below 0.9 of the previous one). Damping always made the
    // iteration with terms converge linearly at ~0.7 per reweighting and stop at max_reweightings
    // (3 gyros with a dominant flicker floor: change 5e-3 after 20); undamped it converges in ~10.
    const double d = options.lifted_weights_damping;
    const bool damp = it > 0 && (!lay.extra() || !(RelativeChange(c.set, *st, next) < 0.9 * previous_change));
    if (lift && damp) next.q_d = d * st->q_d + (1.0 - d) * ql;
    if (lay.extra() && damp && next.e.rows() == st->e.rows() && next.e.cols() == st->e.cols() &&
        next.e.allFinite()) {
      next.e = d * st->e + (1.0 - d) * next.e;
    }
    if (!next.r_d.allFinite() || !next.q_d.allFinite() || (next.e.size() > 0 && !next.e.allFinite())) {
      return FailedPreconditionError("the reweighting reached a degenerate (non-finite) state");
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
  ceres::Problem problem;
  SetupProblem(&problem, lay, &r.th, r.ne);
  const SolveOutcome so = Solve(&problem, c.options.max_solver_iterations, c.options.chi2_tolerance);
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
    if (!InteriorGlsSolve(ne, lay, &th, &so)) so = Solve(&problem, options.max_solver_iterations, options.chi2_tolerance);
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
