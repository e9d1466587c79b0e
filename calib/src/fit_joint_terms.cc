// The joint fit's extra-term families (fit_joint_internal.h; fit.h ExtraTermFamily): the selection by
// backward elimination under stage 1's weights, and the report of the selected terms.

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "fit_joint_internal.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/core/delta_method.h"

namespace vgyro::joint_internal {

// phi (per sample) of a family -> the SI field of ExtraNoiseTerms, and the first-order SE of it.
double TermValue(int fam, double phi, double T) {
  phi = std::max(phi, 0.0);
  switch (fam) {
    case 0: return T * std::sqrt(phi / 3.0);
    case 1: return std::sqrt(phi / kBiasInstabilityFactor);
    case 2: return std::sqrt(phi);
    default: return std::sqrt(2.0 * phi) / T;
  }
}

// x = a sqrt(phi): se_x = a se / (2 sqrt(phi)) (delta method); at phi = 0, the bound a sqrt(se).
double TermStderr(int fam, double phi, double se, double T) {
  return SqrtStderr(phi, se, TermValue(fam, 1.0, T), SqrtStderrAtZero::kBound);
}

void SetTermField(ExtraNoiseTerms* t, int fam, double v) {
  switch (fam) {
    case 0: t->quantization_rad = v; break;
    case 1: t->bias_instability_rad_s = v; break;
    case 2: t->gauss_markov_sigma_rad_s = v; break;
    default: t->rate_ramp_rad_s2 = v; break;
  }
}

StatusOr<Layout> SelectExtraTerms(const ReweightContext& c, const Theta& th1, const ModelState& st1,
                                  JointFitResult* out) {
  const AllanCovarianceSet& set = c.set;
  const JointFitOptions& options = c.options;
  const int g = set.num_gyros();
  const int K = static_cast<int>(set.m.size());
  const double T = set.sample_period_s;
  out->term_selection.resize(kNumExtraTermFamilies);
  out->terms_upper_bound.assign(static_cast<size_t>(g), ExtraNoiseTerms{});
  for (int f = 0; f < kNumExtraTermFamilies; ++f) out->term_selection[f].family = static_cast<ExtraTermFamily>(f);
  std::vector<int> cand;
  for (ExtraTermFamily f : options.extra_term_candidates) {
    const int id = static_cast<int>(f);
    if (std::find(cand.begin(), cand.end(), id) == cand.end()) cand.push_back(id);
  }
  for (ExtraTermFamily f : options.required_terms) {
    const int id = static_cast<int>(f);
    if (std::find(cand.begin(), cand.end(), id) == cand.end()) cand.push_back(id);
  }
  std::sort(cand.begin(), cand.end());
  // The Gauss-Markov grid: its Allan variance peaks at tau = 1.89 Tc; the peak must lie within the
  // scales (a factor 2 inside both ends) to be told apart from white noise and random walk.
  std::vector<double> tc_grid;
  {
    // Below ~10 samples the discrete-time process departs from the continuous-time Allan formula.
    const double lo = std::max(10.0, 2.0 * static_cast<double>(set.m.front()) / 1.89);
    const double hi = 0.5 * static_cast<double>(set.m.back()) / 1.89;
    for (double tc = lo; tc <= hi * 1.0001; tc *= std::pow(10.0, 0.125)) tc_grid.push_back(tc);
  }
  auto drop = [&](int id, const std::string& why) {
    auto it = std::find(cand.begin(), cand.end(), id);
    if (it == cand.end()) return;
    cand.erase(it);
    out->term_selection[id].note = why;
    out->notes.push_back(std::string("extra term ") + ExtraTermFamilyName(static_cast<ExtraTermFamily>(id)) +
                         " not fitted: " + why);
  };
  if (tc_grid.empty()) {
    drop(2, "the scales span too short a range for a Gauss-Markov peak (needs tau_max / tau_min >= 8)");
  }
  // Each family needs a scale of its own per gyro, with some left for the test: K >= 2 + families + 2.
  for (int id : {2, 3, 1, 0}) {
    if (K < 4 + static_cast<int>(cand.size())) {
      drop(id, "too few scales (" + std::to_string(K) + ") for " + std::to_string(cand.size()) +
                   " extra families beside R and Q");
    }
  }
  for (int id : cand) out->term_selection[id].candidate = true;
  Layout lay0 = MakeLayout(g, options.full_r);
  if (cand.empty()) return lay0;

  // The full candidate set; Tc profiled over the grid when Gauss-Markov is a candidate.
  const bool has_gm = std::find(cand.begin(), cand.end(), 2) != cand.end();
  FixedFit cur;
  double tc = 0.0;
  if (has_gm) {
    std::vector<double> chi2(tc_grid.size(), std::numeric_limits<double>::infinity());
    for (size_t k = 0; k < tc_grid.size(); ++k) {
      FixedFit f = SolveFixed(c, MakeLayout(g, options.full_r, cand, tc_grid[k]), th1, st1, st1);
      if (!f.ok) continue;
      chi2[k] = f.chi2;
      if (!cur.ok || f.chi2 < cur.chi2) {
        cur = std::move(f);
        tc = tc_grid[k];
      }
    }
    if (cur.ok) {
      // Refine Tc by a parabola in log Tc through the best grid point and its neighbours.
      const size_t kb = static_cast<size_t>(std::min_element(chi2.begin(), chi2.end()) - chi2.begin());
      if (kb > 0 && kb + 1 < tc_grid.size() && std::isfinite(chi2[kb - 1]) && std::isfinite(chi2[kb + 1])) {
        const double h = std::log(tc_grid[kb + 1] / tc_grid[kb]);
        const double d1 = 0.5 * (chi2[kb + 1] - chi2[kb - 1]) / h;
        const double d2 = (chi2[kb + 1] - 2.0 * chi2[kb] + chi2[kb - 1]) / (h * h);
        if (d2 > 0.0) {
          const double step = std::clamp(-d1 / d2, -h, h);
          const double tc_ref = tc_grid[kb] * std::exp(step);
          FixedFit f = SolveFixed(c, MakeLayout(g, options.full_r, cand, tc_ref), th1, st1, st1);
          if (f.ok && f.chi2 < cur.chi2) {
            cur = std::move(f);
            tc = tc_ref;
          }
        }
      }
      const double best = std::min(cur.chi2, *std::min_element(chi2.begin(), chi2.end()));
      double lo = tc, hi = tc;
      for (size_t k = 0; k < tc_grid.size(); ++k) {
        if (chi2[k] <= best + 3.84) {
          lo = std::min(lo, tc_grid[k]);
          hi = std::max(hi, tc_grid[k]);
        }
      }
      out->gauss_markov_tau_s = tc * T;
      out->gauss_markov_tau_low_s = lo * T;
      out->gauss_markov_tau_high_s = hi * T;
    } else {
      drop(2, "no fit on the correlation-time grid succeeded");
    }
  }
  Layout lay = MakeLayout(g, options.full_r, cand, has_gm && cur.ok ? tc : 0.0);
  if (!cur.ok) cur = SolveFixed(c, lay, th1, st1, st1);
  if (!cur.ok) {
    out->notes.push_back("extra terms not fitted: the fit with every candidate failed (" + cur.message + ")");
    for (int id : cand) out->term_selection[id].note = "the fit with every candidate failed";
    return lay0;
  }
  const double alpha = options.term_selection_alpha;
  while (!lay.fam.empty()) {
    const ModelState start = StateFromTheta(cur.th, lay, c.sc);
    int worst = -1;
    double worst_p = -1.0;
    FixedFit worst_fit;
    for (size_t k = 0; k < lay.fam.size(); ++k) {
      const int id = lay.fam[k];
      std::vector<int> rest = lay.fam;
      rest.erase(rest.begin() + static_cast<std::ptrdiff_t>(k));
      const Layout lr = MakeLayout(g, options.full_r, rest, lay.gm_tc_samples);
      FixedFit f = SolveFixed(c, lr, cur.th, st1, start);
      ExtraTermSelection& ts = out->term_selection[id];
      ts.dof = g + (id == 2 ? 1 : 0);
      if (!f.ok) {  // the nested fit failed: the family cannot be tested, so it stays (p = 0)
        ts.chi2_improvement = 0.0;
        ts.p_value = 0.0;
        continue;
      }
      ts.chi2_improvement = std::max(0.0, f.chi2 - cur.chi2);
      ts.p_value = ChiSquareSurvival(ts.chi2_improvement, ts.dof);
      if (ts.p_value > worst_p) {
        worst_p = ts.p_value;
        worst = static_cast<int>(k);
        worst_fit = std::move(f);
      }
    }
    if (worst < 0 || worst_p <= alpha) break;
    // Remove it; its bound comes from the unconstrained GLS solution of the fit that still held it.
    const int id = lay.fam[worst];
    const Eigen::VectorXd phin = cur.ne.phin_gls();
    const Eigen::MatrixXd hinv = cur.ne.h_inverse();
    double worst_bound = 0.0;
    for (int i = 0; i < g; ++i) {
      const int idx = lay.off_e() + worst * g + i;
      const double phi_up = c.sc.e[id] * (std::max(phin(idx), 0.0) + 2.0 * std::sqrt(std::max(hinv(idx, idx), 0.0)));
      const double v = TermValue(id, phi_up, T);
      SetTermField(&out->terms_upper_bound[i], id, v);
      worst_bound = std::max(worst_bound, v);
    }
    if (id == 2) {
      for (auto& b : out->terms_upper_bound) b.gauss_markov_tau_s = lay.gm_tc_samples * T;
    }
    {
      const ExtraTermSelection& ts = out->term_selection[id];
      std::ostringstream os;
      os.precision(3);
      constexpr const char* kUnit[] = {"rad", "rad/s", "rad/s", "rad/s^2"};
      os << "extra term " << ExtraTermFamilyName(static_cast<ExtraTermFamily>(id))
         << " not supported by the data (likelihood ratio " << ts.chi2_improvement << " for " << ts.dof
         << " parameters, p = " << ts.p_value << " > " << alpha << "); every gyro's value <= " << worst_bound << " "
         << kUnit[id] << " (2 sigma)";
      out->notes.push_back(os.str());
    }
    std::vector<int> rest = lay.fam;
    rest.erase(rest.begin() + worst);
    lay = MakeLayout(g, options.full_r, rest, lay.gm_tc_samples);
    cur = std::move(worst_fit);
  }
  for (int id : lay.fam) out->term_selection[id].selected = true;
  if (std::find(lay.fam.begin(), lay.fam.end(), 2) == lay.fam.end()) {
    lay.gm_tc_samples = 0.0;
  }
  return lay;
}
void ReportExtraTerms(const ReweightContext& c, const Layout& lay, const Theta& th, const ModelState& st,
                      const NormalEquations& ne, const FitSummary& sum, const Eigen::MatrixXd& cov_phi,
                      JointFitResult* out_io) {
  const AllanCovarianceSet& set = c.set;
  const JointFitOptions& options = c.options;
  const int g = lay.g;
  JointFitResult& out = *out_io;
  auto name = [&](int i) { return GyroName(set, i); };
  auto sd = [&](int idx) { return std::sqrt(std::max(0.0, cov_phi(idx, idx))); };
  // Extra terms: values, standard errors, support (z score) and the nested chi^2 test.
  if (options.extra_terms) {
    const double T = set.sample_period_s;
    out.terms.assign(static_cast<size_t>(g), ExtraNoiseTerms{});
    out.terms_stderr.assign(static_cast<size_t>(g), ExtraNoiseTerms{});
    out.term_support.assign(static_cast<size_t>(g), ExtraTermSupport{});
    for (size_t f = 0; f < lay.fam.size(); ++f) {
      const int id = lay.fam[f];
      for (int i = 0; i < g; ++i) {
        const double phi = st.e(i, id);
        SetTermField(&out.terms[i], id, TermValue(id, phi, T));
        if (id == 2) out.terms[i].gauss_markov_tau_s = phi > 0.0 ? lay.gm_tc_samples * T : 0.0;
        if (!out.standard_errors_available) continue;
        const double se = sd(lay.off_e() + static_cast<int>(f) * g + i);
        SetTermField(&out.terms_stderr[i], id, TermStderr(id, phi, se, T));
        if (id == 2 && phi > 0.0) {
          // The profile interval (95 %) as a symmetric standard error: (high - low) / (2 x 1.96).
          out.terms_stderr[i].gauss_markov_tau_s = (out.gauss_markov_tau_high_s - out.gauss_markov_tau_low_s) / 3.92;
        }
        const double z = se > 0 ? phi / se : 0.0;
        const bool supported = z > options.support_sigmas;
        ExtraTermSupport& ts = out.term_support[i];
        switch (id) {
          case 0: ts.quantization_z = z; ts.quantization_supported = supported; break;
          case 1: ts.bias_instability_z = z; ts.bias_instability_supported = supported; break;
          case 2: ts.gauss_markov_z = z; ts.gauss_markov_supported = supported; break;
          default: ts.rate_ramp_z = z; ts.rate_ramp_supported = supported; break;
        }
      }
    }
    if (lay.extra()) {
      // Nested model: the same weights, the selected extra terms fixed at 0.
      Theta th0 = th;
      std::fill(th0.e.begin(), th0.e.end(), 0.0);
      ceres::Problem p0;
      SetupProblem(&p0, lay, &th0, ne);
      p0.SetParameterBlockConstant(th0.e.data());
      const SolveOutcome so0 = Solve(&p0, options.max_solver_iterations);
      if (so0.ok) {
        out.extra_terms_chi2_improvement = std::max(0.0, 2.0 * (so0.final_cost - sum.final_cost));
        out.extra_terms_dof = lay.n_e();
      }
    }
    std::ostringstream os;
    os.precision(4);
    os << "extra terms selected (backward elimination, likelihood ratio at alpha = " << options.term_selection_alpha
       << "):";
    if (lay.fam.empty()) os << " none";
    for (int id : lay.fam) {
      const ExtraTermSelection& ts = out.term_selection[id];
      os << " " << ExtraTermFamilyName(static_cast<ExtraTermFamily>(id)) << " (chi2 " << ts.chi2_improvement << " for "
         << ts.dof << ", p = " << ts.p_value << ")";
    }
    if (lay.extra()) {
      os << "; chi2 improvement " << out.extra_terms_chi2_improvement << " for " << out.extra_terms_dof
         << " parameters; supported per gyro:";
      bool any = false;
      for (int i = 0; i < g; ++i) {
        const ExtraTermSupport& ts = out.term_support[i];
        const bool flags[] = {ts.quantization_supported, ts.bias_instability_supported, ts.gauss_markov_supported,
                              ts.rate_ramp_supported};
        for (int id = 0; id < kNumExtraTermFamilies; ++id) {
          if (!flags[id]) continue;
          os << " " << ExtraTermFamilyName(static_cast<ExtraTermFamily>(id)) << "(" << name(i) << ")";
          any = true;
        }
      }
      if (!any) os << " none";
      if (std::find(lay.fam.begin(), lay.fam.end(), 2) != lay.fam.end()) {
        os << "; Gauss-Markov Tc = " << out.gauss_markov_tau_s << " s (95 % profile interval "
           << out.gauss_markov_tau_low_s << " .. " << out.gauss_markov_tau_high_s << " s)";
      }
    }
    out.notes.push_back(os.str());
  }
}

}  // namespace vgyro::joint_internal
