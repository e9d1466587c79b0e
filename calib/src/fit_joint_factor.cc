// The joint fit's Q structure (fit_joint_internal.h; fit.h JointFitOptions::q_structure): a factor
// model Q = F F' + diag(D) of rank r = 0..k, chosen by BIC on the whitened chi^2 of every candidate
// under the same weights (those of the full fit), then reweighted under its own weights.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "fit_joint_internal.h"
#include "vgyro/core/chi_square.h"

namespace vgyro::joint_internal {

int LedermannBound(int g) {
  int r = 0;
  while (r + 1 <= g && (g - r - 1) * (g - r - 1) >= g + r + 1) ++r;
  return r;
}

namespace {

// One layout solved under the normal equations ne (fixed weights) from theta t (updated in place).
bool SolveUnder(const ReweightContext& c, const NormalEquations& ne, const Layout& lay, Theta* t, double* chi2) {
  SolveOutcome so;
  if (!InteriorGlsSolve(ne, lay, t, &so)) {
    so = SolveLayout(ne, lay, t, c.options.max_solver_iterations, c.options.chi2_tolerance);
  }
  if (!so.ok || !std::isfinite(so.final_cost)) return false;
  *chi2 = 2.0 * so.final_cost + ne.constant;
  return true;
}

}  // namespace

Status SelectQStructure(const ReweightContext& c, Layout* lay, Theta* th, ModelState* st, FitSummary* sum,
                        NormalEquations* ne, JointFitResult* out) {
  const JointFitOptions& options = c.options;
  if (options.q_structure == QStructure::kFull) return OkStatus();
  if (sum->termination == FitTermination::kSolverFailure) {
    out->notes.push_back("Q structure: the full fit failed, no factor model was tried");
    return OkStatus();
  }
  const int g = lay->g;
  const int bound = LedermannBound(g);
  int r_lo = 0, r_hi = std::min(options.max_factor_rank, bound);
  if (options.q_structure == QStructure::kFactor && options.factor_rank >= 0) {
    if (options.factor_rank > bound) {
      return OutOfRangeError("joint fit: factor rank " + std::to_string(options.factor_rank) +
                                  " is not identified for " + std::to_string(g) + " gyros (Ledermann bound " +
                                  std::to_string(bound) + ")");
    }
    r_lo = r_hi = options.factor_rank;
  }
  const double n_eff = static_cast<double>(lay->n_pairs) * static_cast<double>(c.set.m.size());
  const double ln_n = std::log(n_eff);
  out->q_selection_n_eff = n_eff;
  // Every candidate under the full fit's final weights, so that the chi^2 are comparable.
  VGYRO_ASSIGN_OR_RETURN(const NormalEquations ne0, BuildNormalEquations(c.set, c.km, *lay, c.sc, *st));
  JointQCandidate full;
  full.structure = "full";
  full.rank = g;
  full.num_parameters = lay->n_q();
  {
    Theta t = *th;
    full.ok = SolveUnder(c, ne0, *lay, &t, &full.chi2);
    full.bic = full.ok ? full.chi2 + full.num_parameters * ln_n : HUGE_VAL;
  }
  std::vector<Theta> thetas;
  std::vector<JointQCandidate>& cands = out->q_candidates;
  cands.clear();
  if (options.q_structure == QStructure::kAuto) {
    cands.push_back(full);
    thetas.push_back(*th);
  }
  for (int r = r_lo; r <= r_hi; ++r) {
    Layout lr = *lay;
    lr.q_rank = r;
    Theta t = *th;
    t.lq = FactorThetaFromQ(st->q_d / c.sc.q, lr);
    JointQCandidate q;
    q.structure = "factor";
    q.rank = r;
    q.num_parameters = lr.n_tq();
    q.ok = SolveUnder(c, ne0, lr, &t, &q.chi2);
    q.bic = q.ok ? q.chi2 + q.num_parameters * ln_n : HUGE_VAL;
    if (q.ok && full.ok) {
      q.lrt_statistic = std::max(0.0, q.chi2 - full.chi2);
      q.lrt_dof = full.num_parameters - q.num_parameters;
      q.lrt_p_value = q.lrt_dof > 0 ? ChiSquareSurvival(q.lrt_statistic, q.lrt_dof) : 1.0;
    }
    cands.push_back(q);
    thetas.push_back(std::move(t));
  }
  const size_t first_factor = options.q_structure == QStructure::kAuto ? 1 : 0;
  for (size_t k = first_factor; k + 1 < cands.size(); ++k) {
    JointQCandidate& a = cands[k];
    const JointQCandidate& b = cands[k + 1];
    if (!a.ok || !b.ok) continue;
    a.step_lrt_statistic = std::max(0.0, a.chi2 - b.chi2);
    a.step_lrt_p_value = ChiSquareSurvival(a.step_lrt_statistic, b.num_parameters - a.num_parameters);
  }
  int best = -1;
  const bool lrt = options.q_rank_criterion == JointFitOptions::QRankCriterion::kSequentialLrt;
  if (!lrt) {
    for (size_t k = 0; k < cands.size(); ++k) {
      if (cands[k].ok && (best < 0 || cands[k].bic < cands[static_cast<size_t>(best)].bic)) best = static_cast<int>(k);
    }
  } else {
    size_t k = first_factor;
    while (k < cands.size() && !cands[k].ok) ++k;
    while (k + 1 < cands.size() && cands[k + 1].ok && cands[k].step_lrt_p_value < options.q_rank_alpha) ++k;
    if (k < cands.size() && cands[k].ok) best = static_cast<int>(k);
    if (first_factor == 1 && cands[0].ok && (best < 0 || cands[static_cast<size_t>(best)].lrt_p_value < options.q_rank_alpha)) {
      best = 0;
    }
  }
  std::ostringstream os;
  os.precision(6);
  os << "Q structure (" << QStructureName(options.q_structure) << ", "
     << (lrt ? "sequential likelihood-ratio test at alpha = " + std::to_string(options.q_rank_alpha) + "; "
             : std::string())
     << "BIC = chi2 + p ln n_eff, n_eff = " << static_cast<long long>(n_eff)
     << " whitened residuals; under the full fit's weights):";
  for (const JointQCandidate& q : cands) {
    os << " " << (q.structure == "full" ? std::string("full") : "r=" + std::to_string(q.rank));
    if (!q.ok) {
      os << " failed;";
      continue;
    }
    os << " chi2 " << q.chi2 << " p " << q.num_parameters << " BIC " << q.bic;
    if (q.structure == "factor" && q.lrt_dof > 0) {
      os << " (LR vs full " << q.lrt_statistic << " for " << q.lrt_dof << ", p = " << q.lrt_p_value;
      if (q.step_lrt_statistic > 0.0) os << "; vs rank " << q.rank + 1 << " " << q.step_lrt_statistic << ", p = " << q.step_lrt_p_value;
      os << ")";
    }
    os << ";";
  }
  if (best < 0) {
    os << " no candidate could be fitted: the full Q is kept";
    out->notes.push_back(os.str());
    return OkStatus();
  }
  const JointQCandidate& chosen = cands[static_cast<size_t>(best)];
  os << " chosen: " << (chosen.structure == "full" ? std::string("full") : "factor rank " + std::to_string(chosen.rank));
  if (chosen.structure == "full") {
    out->notes.push_back(os.str());
    return OkStatus();
  }
  // Reweight the chosen factor model under its own weights; a numerical failure keeps the full fit.
  const Layout lay_full = *lay;
  const Theta th_full = *th;
  const ModelState st_full = *st;
  const FitSummary sum_full = *sum;
  const NormalEquations ne_full = *ne;
  lay->q_rank = chosen.rank;
  *th = thetas[static_cast<size_t>(best)];
  if (!options.factor_reweight) {
    out->notes.push_back(os.str());
    return OkStatus();
  }
  const Status s = Reweight(c, *lay, th, st, sum, ne);
  if (!s.ok() || sum->termination == FitTermination::kSolverFailure) {
    const std::string why = s.ok() ? sum->message : s.message();
    *lay = lay_full;
    *th = th_full;
    *st = st_full;
    *sum = sum_full;
    *ne = ne_full;
    os << "; its reweighting failed numerically (" << why << "): the full Q is kept";
  }
  out->notes.push_back(os.str());
  return OkStatus();
}

}  // namespace vgyro::joint_internal
