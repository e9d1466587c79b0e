// Monte Carlo of the model-adequacy test (calib/adequacy.h, docs/calibration.md §7): false-alarm rate on
// records simulated from the fitted family, and power against a term outside it (Gauss-Markov, flicker
// floor, tone on gyro 0) as a function of its size (max relative change of gyro 0's Allan variance).
//
//   adequacy_montecarlo [SEEDS [LOG2N [GYROS [METHOD [TERM [SIZES [SCREEN]]]]]]]
//     SEEDS 100, LOG2N 20, GYROS 2, METHOD joint|paper|joint-bi, TERM all|none|gm|bi|tone, SIZES "0.05,0.1,0.2,0.4",
//     SCREEN 0|1 (the scale screen; default 0: the test's own power)
// joint-bi: the joint fit with --extra-terms and the bias instability as the only candidate; the line then
// also counts the records where the floor was selected (its likelihood-ratio test, fit.h) and supported
// on gyro 0 at 2 standard errors (the adequacy covariance of a fit with extra terms is being revised).
// SEEDS 0 prints the noise-free prediction only.
// rec-Q00/true: the mean over the records of gyro 0's reported Q (the model file's) over its true value.
// Prints one line per (term, size): rejections / seeds, the rate and its binomial standard error, and the
// mean chi2/dof. Then the noise-free prediction: the same fit and test on the record's expected Allan
// covariances (the model's plus the term's exact sampled Allan variance) give chi2 = lambda, the
// noncentrality of the statistic under that alternative (what of the term R and Q cannot absorb, in units
// of the estimator covariance), the power lambda predicts for the test (noncentral chi-square on its dof at
// its level) and for a one-sided test aimed at that term's shape, Phi(sqrt(lambda) - z_(1 - alpha)) (in the
// Gaussian approximation, the most powerful level-alpha test of these Allan covariances against that
// alternative: no test of them can do better).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "adequacy_sim.h"
#include "vgyro/allan/allan.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/models/theory.h"

using vgyro::testing::OutsideTerm;

namespace {

struct Tally {
  int rejected = 0, runs = 0, failed = 0;
  int floor_selected = 0;  // joint-bi: bias instability selected and supported on gyro 0
  double q_ratio_sum = 0.0;  // gyro 0's reported Q (the model's) over its true Q
  double chi2_per_dof_sum = 0.0;
};

Tally Run(const vgyro::ArrayNoiseModel& model, std::int64_t n, int seeds, vgyro::CalibrationMethod method,
          bool fit_floor, const vgyro::testing::OutsideTermSpec& spec, bool screen) {
  Tally t;
  for (int s = 0; s < seeds; ++s) {
    const vgyro::GyroRecord rec = vgyro::testing::SimulateWithOutsideTerm(model, n, 5000 + static_cast<std::uint64_t>(s), spec);
    vgyro::CalibrationOptions opt;
    opt.method = method;
    opt.require_identified_q = false;
    // The scale screen (on by default for the joint fit) would leave out the short scales a short-memory
    // term biases, and so hide it from the test; the power of the test itself is measured without it.
    opt.screen_scales = screen;
    if (fit_floor) {
      opt.joint.extra_terms = true;
      opt.joint.extra_term_candidates = {vgyro::ExtraTermFamily::kBiasInstability};
    }
    auto cal = vgyro::CalibrateRecord(rec, opt);
    if (!cal.ok() || !cal->adequacy) {
      ++t.failed;
      continue;
    }
    ++t.runs;
    t.rejected += cal->adequacy->adequate ? 0 : 1;
    t.chi2_per_dof_sum += cal->adequacy->chi2 / cal->adequacy->dof;
    t.q_ratio_sum += cal->model.Q_rad2_per_s3()(0, 0) / model.Q_rad2_per_s3()(0, 0);
    if (fit_floor && cal->joint) {
      const auto& j = *cal->joint;
      bool selected = false;
      for (const auto& sel : j.term_selection) {
        selected = selected || (sel.family == vgyro::ExtraTermFamily::kBiasInstability && sel.selected);
      }
      if (selected && !j.term_support.empty() && j.term_support[0].bias_instability_supported) ++t.floor_selected;
    }
  }
  return t;
}

// The Allan covariances a record of n samples with the term has on average (overlapping octave scales).
vgyro::AllanCovarianceSet ExpectedSet(const vgyro::ArrayNoiseModel& model, std::int64_t n,
                                      const vgyro::testing::OutsideTermSpec& spec) {
  const double T = model.sample_period_s();
  const double size = vgyro::testing::OutsideTermSize(model, n, spec);
  vgyro::AllanCovarianceSet set;
  set.estimator = vgyro::AllanEstimator::kOverlapping;
  set.sample_period_s = T;
  set.num_samples = n;
  set.gyro_names = model.gyro_names();
  set.m = *vgyro::MakeScales("octave", n, set.estimator);
  for (std::int64_t m : set.m) {
    const double md = static_cast<double>(m);
    // The simulator integrates the random walk over each interval: E[AC] = R / tau + Q tau / 3 exactly.
    Eigen::MatrixXd ac = model.R_rad2_per_s() / (md * T) + model.Q_rad2_per_s3() * (md * T / 3.0);
    double extra = 0.0;
    switch (spec.kind) {
      case OutsideTerm::kNone: break;
      case OutsideTerm::kGaussMarkov:  // AR(1) samples
        extra = size * size * vgyro::SampledGaussMarkovAllanShape(md, spec.tc_s / T);
        break;
      case OutsideTerm::kBiasInstability: {  // the simulator's bank of kFlickerRelaxations relaxations
        double sum = 0.0, tc = 1.0;
        for (int j = 0; j < vgyro::kFlickerRelaxations; ++j, tc *= 4.0) sum += vgyro::SampledGaussMarkovAllanShape(md, tc);
        extra = 2.0 * std::log(2.0) / M_PI * size * size * vgyro::FlickerRelaxationVariance() * sum;
        break;
      }
      case OutsideTerm::kTone: {  // sampled sinusoid, averaged over the phase: A^2 sin^4(m w/2) / (m sin(w/2))^2
        const double w = 2.0 * M_PI * spec.freq_hz * T, s = std::sin(md * w / 2.0), d = md * std::sin(w / 2.0);
        extra = size * size * s * s * s * s / (d * d);
        break;
      }
    }
    ac(0, 0) += extra;
    set.ac.push_back(ac);
    set.count.push_back(n - 2 * m + 1);
  }
  return set;
}

// P(X > x) for X noncentral chi-square (nu, lambda): the Poisson(lambda / 2) mixture of central ones, summed
// over the Poisson terms within 12 sd of the mean (the rest weigh below 1e-30).
double NoncentralChiSquareSurvival(double x, double nu, double lambda) {
  const double h = 0.5 * lambda, spread = 12.0 * std::sqrt(h) + 12.0;
  double sum = 0.0;
  for (int j = static_cast<int>(std::max(0.0, h - spread)); j <= static_cast<int>(h + spread); ++j) {
    const double log_w = -h + (j > 0 ? j * std::log(h) : 0.0) - std::lgamma(j + 1.0);
    sum += std::exp(log_w) * vgyro::ChiSquareSurvival(x, nu + 2.0 * j);
  }
  return std::min(sum, 1.0);
}

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 100;
  const int log2n = argc > 2 ? std::atoi(argv[2]) : 20;
  const int g = argc > 3 ? std::atoi(argv[3]) : 2;
  const std::string method_s = argc > 4 ? argv[4] : "joint";
  const std::string term_s = argc > 5 ? argv[5] : "all";
  const std::string sizes_s = argc > 6 ? argv[6] : "0.05,0.1,0.2,0.4";
  const bool screen = argc > 7 ? std::atoi(argv[7]) != 0 : false;
  const std::int64_t n = std::int64_t{1} << log2n;
  const auto method = method_s == "paper" ? vgyro::CalibrationMethod::kPaper : vgyro::CalibrationMethod::kJoint;
  const bool fit_floor = method_s == "joint-bi";
  std::vector<double> sizes;
  {
    std::stringstream ss(sizes_s);
    std::string tok;
    while (std::getline(ss, tok, ',')) sizes.push_back(std::atof(tok.c_str()));
  }
  const vgyro::ArrayNoiseModel model = vgyro::testing::AdequacyTestModel(g);
  std::printf("adequacy Monte Carlo: %d gyros, N = 2^%d, %d seeds, %s fit, significance 0.01, scale screen %s\n", g,
              log2n, seeds, method_s.c_str(), screen ? "on" : "off");
  std::printf("%-18s %6s %10s %8s %8s %12s %9s %6s %8s %9s\n", "term", "size", "rejected", "rate", "se", "chi2/dof",
              "lambda", "dof", "pred", "bound");
  std::printf("%-18s %6s %10s %8s %8s %12s %9s %6s %8s %9s %s\n", "", "", "", "", "", "", "", "", "", "",
              fit_floor ? "Q00/true rec-Q00/true floor-selected" : "Q00/true rec-Q00/true");
  std::vector<OutsideTerm> terms;
  if (term_s == "all" || term_s == "none") terms.push_back(OutsideTerm::kNone);
  if (term_s == "all" || term_s == "gm") terms.push_back(OutsideTerm::kGaussMarkov);
  if (term_s == "all" || term_s == "bi") terms.push_back(OutsideTerm::kBiasInstability);
  if (term_s == "all" || term_s == "tone") terms.push_back(OutsideTerm::kTone);
  const auto t0 = std::chrono::steady_clock::now();
  for (OutsideTerm term : terms) {
    const std::vector<double> sz = term == OutsideTerm::kNone ? std::vector<double>{0.0} : sizes;
    for (double size : sz) {
      vgyro::testing::OutsideTermSpec spec;
      spec.kind = term;
      spec.relative_change = size;
      const Tally t = Run(model, n, seeds, method, fit_floor, spec, screen);
      const double rate = t.runs ? static_cast<double>(t.rejected) / t.runs : 0.0;
      // The noise-free prediction (joint fit on the expected set; the scale screen needs samples).
      double lambda = NAN, dof = NAN, pred = NAN, pred1 = NAN, q_bias = NAN;
      {
        vgyro::CalibrationOptions opt;
        opt.method = vgyro::CalibrationMethod::kJoint;
        opt.require_identified_q = false;
        auto cal = vgyro::CalibrateAllanSet(ExpectedSet(model, n, spec), opt);
        if (cal.ok() && cal->adequacy) {
          lambda = cal->adequacy->chi2;
          dof = cal->adequacy->dof;
          const double alpha = cal->adequacy->significance;
          pred = NoncentralChiSquareSurvival(vgyro::ChiSquareUpperQuantile(alpha, dof), dof, lambda);
          const double z_alpha = std::sqrt(vgyro::ChiSquareUpperQuantile(2.0 * alpha, 1.0));
          pred1 = 0.5 * std::erfc(-(std::sqrt(lambda) - z_alpha) / std::sqrt(2.0));
          // How much of the term the fitted random walk took: gyro 0's fitted Q over its true Q.
          q_bias = cal->joint->q_d_fit(0, 0) / (model.Q_rad2_per_s3()(0, 0) * model.sample_period_s());
        }
      }
      std::printf("%-18s %6.3f %5d/%-4d %8.3f %8.3f %12.3f %9.3g %6.0f %8.3f %9.3f %8.3f %8.3f%s%s\n",
                  vgyro::testing::OutsideTermName(term), size, t.rejected, t.runs, rate,
                  std::sqrt(rate * (1 - rate) / std::max(t.runs, 1)), t.runs ? t.chi2_per_dof_sum / t.runs : 0.0,
                  lambda, dof, pred, pred1, q_bias, t.runs ? t.q_ratio_sum / t.runs : NAN,
                  fit_floor ? (" " + std::to_string(t.floor_selected) + "/" + std::to_string(t.runs)).c_str() : "",
                  t.failed ? (" (" + std::to_string(t.failed) + " failed)").c_str() : "");
      std::fflush(stdout);
    }
  }
  std::printf("wall %.1f s\n", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return 0;
}
