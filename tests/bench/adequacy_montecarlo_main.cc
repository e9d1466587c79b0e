// Monte Carlo of the model-adequacy test (calib/adequacy.h, docs/calibration.md §7): false-alarm rate on
// records simulated from the fitted family, and power against a term outside it (Gauss-Markov, flicker
// floor, tone on gyro 0) as a function of its size (max relative change of gyro 0's Allan variance).
//
//   adequacy_montecarlo [SEEDS [LOG2N [GYROS [METHOD [TERM [SIZES]]]]]]
//     SEEDS 100, LOG2N 20, GYROS 2, METHOD joint|paper, TERM all|none|gm|bi|tone, SIZES "0.05,0.1,0.2,0.4",
//     SCREEN 0|1 (the scale screen; default 0: the test's own power)
// Prints one line per (term, size): rejections / seeds, the rate and its binomial standard error, and the
// mean chi2/dof.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "adequacy_sim.h"

using vgyro::testing::OutsideTerm;

namespace {

struct Tally {
  int rejected = 0, runs = 0, failed = 0;
  double chi2_per_dof_sum = 0.0;
};

Tally Run(const vgyro::ArrayNoiseModel& model, std::int64_t n, int seeds, vgyro::CalibrationMethod method,
          const vgyro::testing::OutsideTermSpec& spec, bool screen) {
  Tally t;
  for (int s = 0; s < seeds; ++s) {
    const vgyro::GyroRecord rec = vgyro::testing::SimulateWithOutsideTerm(model, n, 5000 + static_cast<std::uint64_t>(s), spec);
    vgyro::CalibrationOptions opt;
    opt.method = method;
    opt.require_identified_q = false;
    // The scale screen (on by default for the joint fit) would leave out the short scales a short-memory
    // term biases, and so hide it from the test; the power of the test itself is measured without it.
    opt.screen_scales = screen;
    auto cal = vgyro::CalibrateRecord(rec, opt);
    if (!cal.ok() || !cal->adequacy) {
      ++t.failed;
      continue;
    }
    ++t.runs;
    t.rejected += cal->adequacy->adequate ? 0 : 1;
    t.chi2_per_dof_sum += cal->adequacy->chi2 / cal->adequacy->dof;
  }
  return t;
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
  std::vector<double> sizes;
  {
    std::stringstream ss(sizes_s);
    std::string tok;
    while (std::getline(ss, tok, ',')) sizes.push_back(std::atof(tok.c_str()));
  }
  const vgyro::ArrayNoiseModel model = vgyro::testing::AdequacyTestModel(g);
  std::printf("adequacy Monte Carlo: %d gyros, N = 2^%d, %d seeds, %s fit, significance 0.01, scale screen %s\n", g,
              log2n, seeds, method_s.c_str(), screen ? "on" : "off");
  std::printf("%-18s %6s %10s %8s %8s %12s\n", "term", "size", "rejected", "rate", "se", "chi2/dof");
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
      const Tally t = Run(model, n, seeds, method, spec, screen);
      const double rate = t.runs ? static_cast<double>(t.rejected) / t.runs : 0.0;
      std::printf("%-18s %6.3f %5d/%-4d %8.3f %8.3f %12.3f%s\n", vgyro::testing::OutsideTermName(term), size,
                  t.rejected, t.runs, rate, std::sqrt(rate * (1 - rate) / std::max(t.runs, 1)),
                  t.runs ? t.chi2_per_dof_sum / t.runs : 0.0,
                  t.failed ? (" (" + std::to_string(t.failed) + " failed)").c_str() : "");
      std::fflush(stdout);
    }
  }
  std::printf("wall %.1f s\n", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return 0;
}
