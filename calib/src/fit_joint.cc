// The joint fit (fit.h): the driver FitJoint, which runs the named steps of fit_joint_internal.h
// (initial point, reweighting stages, final solve, reported Q, standard errors, identifiability,
// extra terms), and the small public helpers of fit.h.
#include <chrono>
#include <cmath>
#include <sstream>
#include <string>

#include "fit_internal.h"
#include "fit_joint_internal.h"
#include "vgyro/calib/fit.h"

namespace vgyro {

using joint_internal::InitialPoint;
using joint_internal::KernelMatrices;
using joint_internal::Layout;
using joint_internal::ModelState;
using joint_internal::NormalEquations;
using joint_internal::ReweightContext;
using joint_internal::Scales;
using joint_internal::Theta;

const char* ExtraTermFamilyName(ExtraTermFamily f) {
  switch (f) {
    case ExtraTermFamily::kQuantization: return "quantization";
    case ExtraTermFamily::kBiasInstability: return "bias_instability";
    case ExtraTermFamily::kGaussMarkov: return "gauss_markov";
    case ExtraTermFamily::kRateRamp: return "rate_ramp";
  }
  return "unknown";
}

StatusOr<ExtraTermFamily> ParseExtraTermFamily(const std::string& name) {
  if (name == "quantization" || name == "q") return ExtraTermFamily::kQuantization;
  if (name == "bias_instability" || name == "bi") return ExtraTermFamily::kBiasInstability;
  if (name == "gauss_markov" || name == "gm") return ExtraTermFamily::kGaussMarkov;
  if (name == "rate_ramp" || name == "ramp") return ExtraTermFamily::kRateRamp;
  return InvalidArgumentError("unknown extra term '" + name +
                              "' (expected quantization, bias_instability, gauss_markov or rate_ramp)");
}

const char* FitTerminationName(FitTermination t) {
  switch (t) {
    case FitTermination::kConverged: return "converged";
    case FitTermination::kMaxReweightings: return "max_reweightings";
    case FitTermination::kSolverFailure: return "solver_failure";
  }
  return "unknown";
}

Status JointFitOptions::Validate() const {
  if (max_reweightings < 1) return InvalidArgumentError("max_reweightings must be >= 1");
  if (!(reweight_tolerance > 0.0)) return InvalidArgumentError("reweight_tolerance must be > 0");
  if (reweighting_acceleration_memory < 0 || reweighting_acceleration_memory > 20) {
    return InvalidArgumentError("reweighting_acceleration_memory must be in [0, 20]");
  }
  if (max_solver_iterations < 1) return InvalidArgumentError("max_solver_iterations must be >= 1");
  if (!(psd_floor_fraction > 0.0) || psd_floor_fraction >= 1.0) {
    return InvalidArgumentError("psd_floor_fraction must be in (0, 1)");
  }
  if (!(chi2_tolerance >= 0.0)) return InvalidArgumentError("chi2_tolerance must be >= 0");
  if (!(support_sigmas > 0.0)) return InvalidArgumentError("support_sigmas must be > 0");
  if (!(term_selection_alpha > 0.0) || term_selection_alpha >= 1.0) {
    return InvalidArgumentError("term_selection_alpha must be in (0, 1)");
  }
  if (factor_rank < -1 || factor_rank > 64) return InvalidArgumentError("factor_rank must be in -1..64");
  if (max_factor_rank < 0) return InvalidArgumentError("max_factor_rank must be >= 0");
  if (!(q_rank_alpha > 0.0) || q_rank_alpha >= 1.0) return InvalidArgumentError("q_rank_alpha must be in (0, 1)");
  for (const auto* list : {&extra_term_candidates, &required_terms}) {
    for (ExtraTermFamily f : *list) {
      const int id = static_cast<int>(f);
      if (id < 0 || id >= kNumExtraTermFamilies) return InvalidArgumentError("unknown extra-term family");
    }
  }
  return paper.Validate();
}

std::string FitSummary::BriefReport() const {
  std::ostringstream os;
  os.precision(4);
  os << method << " fit: " << FitTerminationName(termination);
  if (method == "joint") {
    os << " after " << reweightings << " reweightings (last relative change " << last_relative_change << "), "
       << solver_iterations << " solver iterations";
  }
  os << ", chi2/dof = " << chi2_per_dof << " (" << num_residuals << " residuals, " << num_parameters
     << " parameters)";
  if (!q_is_psd) os << ", Q NOT positive semidefinite";
  os << ", " << fit_time_s << " s";
  if (!message.empty()) os << "; " << message;
  return os.str();
}

bool FitSummary::IsSolutionUsable() const {
  return termination != FitTermination::kSolverFailure && std::isfinite(chi2) && std::isfinite(final_cost);
}

StatusOr<Eigen::VectorXd> OlcWeights(const Eigen::MatrixXd& q, IndefiniteMatrix indefinite) {
  MinimumDriftOptions options;  // the library's one rule (vgyro/models/min_drift_weights.h)
  options.indefinite = indefinite;
  VGYRO_ASSIGN_OR_RETURN(MinimumDrift md, MinimumDriftWeights(q, options));
  return std::move(md.weights);
}

StatusOr<double> DriftEfficiency(const Eigen::MatrixXd& q_hat, const Eigen::MatrixXd& q_true) {
  VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd c_hat, OlcWeights(q_hat, IndefiniteMatrix::kAllow));
  VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd c_opt, OlcWeights(q_true));
  const double best = c_opt.dot(q_true * c_opt);
  const double got = c_hat.dot(q_true * c_hat);
  if (!(got > 0.0)) return FailedPreconditionError("drift efficiency: c' Q c is not positive");
  return best / got;
}

StatusOr<JointFitResult> FitJoint(const AllanCovarianceSet& set, const JointFitOptions& options,
                                  const PaperFitResult* init) {
  const auto t0 = std::chrono::steady_clock::now();
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const int g = set.num_gyros();
  const Layout lay0 = joint_internal::MakeLayout(g, options.full_r);
  const size_t min_scales = static_cast<size_t>(options.extra_terms ? 5 : 3);
  VGYRO_RETURN_IF_ERROR(calib_internal::CheckSet(set, min_scales));
  VGYRO_RETURN_IF_ERROR(calib_internal::CheckDegenerate(set));

  JointFitResult out;
  if (init != nullptr) {
    out.initial = *init;
  } else {
    VGYRO_ASSIGN_OR_RETURN(out.initial, FitPaper(set, options.paper));
  }
  const PaperFitResult& pf = out.initial;
  if (static_cast<int>(pf.gyros.size()) != g) return InvalidArgumentError("initial fit has the wrong size");
  const KernelMatrices km = calib_internal::MakeKernelMatrices(set, false);

  // Initial point: the paper fit projected onto the PSD cone.
  VGYRO_ASSIGN_OR_RETURN(InitialPoint ip, joint_internal::MakeInitialPoint(set, options, pf));
  ModelState st = std::move(ip.st);
  const Scales sc = ip.sc;
  Theta th = std::move(ip.th);

  FitSummary& sum = out.summary;
  sum.method = "joint";
  // Stage 1 without extra terms; with extra_terms the families are then selected under stage 1's
  // weights (SelectExtraTerms) and stage 2 refits with the selected ones, starting from stage 1.
  NormalEquations ne;
  Layout lay = lay0;
  const ReweightContext ctx{set, km, options, sc};
  VGYRO_RETURN_IF_ERROR(joint_internal::ReweightStages(ctx, &lay, &th, &st, &sum, &ne, &out));
  // Q = F F' + diag(D) (q_structure factor | auto): the rank by BIC, then reweighted.
  VGYRO_RETURN_IF_ERROR(joint_internal::SelectQStructure(ctx, &lay, &th, &st, &sum, &ne, &out));

  // Final chi^2 under the final weights, the parameter covariance, and (extra terms) the nested test.
  ceres::Problem problem;
  VGYRO_RETURN_IF_ERROR(joint_internal::FinalSolve(ctx, lay, &th, &st, &sum, &ne, &problem));
  joint_internal::ReportQ(ctx, lay, th, st, ne, &out);
  const Eigen::MatrixXd cov_phi = joint_internal::StandardErrors(ctx, lay, &th, ne, sum, &problem, &out);
  joint_internal::OlcDrift(lay, cov_phi, &out);
  joint_internal::Identifiability(set, pf, &out);
  joint_internal::ReportExtraTerms(ctx, lay, th, st, ne, sum, cov_phi, &out);
  sum.fit_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace vgyro
