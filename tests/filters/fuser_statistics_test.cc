// Every fuser on simulated records of the MATH.md §8 reference array, its output analysed with the
// Allan statistics (output_fit.h): measured R and Q against each fuser's own Predicted(), the §8 table,
// the Kalman filter against OLC and the ARW bound.
//
// Records: K = 16 independent records (seeds 1000..1015) of N = 2^19 samples; every fuser, the
// time-varying Kalman filter included, runs on every record. Each fit gives (R, Q) with a GLS standard
// error. Two SEs of a mean over the K records are used:
//   GLS:       SE_mean = sqrt(sum SE_k^2) / K; exact for a static combiner's output (white noise plus a
//              random walk, output_fit.h), so the static checks use it: |mean - predicted| <= 4 SE_mean,
//              false-alarm rate 6e-5 per check for a Gaussian mean.
//   empirical: SE_mean = sd_k / sqrt(K); for the Kalman filter's output, whose Allan curve is not exactly
//              R/tau + Q tau/3 (so the GLS SE is approximate). (mean - predicted) / SE_mean is then
//              Student t with 15 dof: P(|t| > 4) = 1.2e-3 per check.
// The drift ratio average / OLC is scored by paired log-ratios l_k = log(Q_avg,k / Q_olc,k) on the same
// record (the two estimates share the record's noise), each corrected for the log's bias to second
// order, E[log Q_hat] = log Q - (SE/Q)^2 / 2; mean l against log(c_a'Qc_a / c_o'Qc_o) within 4
// empirical SE (t with 15 dof). This replaces a delta-method SE of the ratio of two means that ignored
// their correlation and was about +-45 % wide at 4 SE.
#include <cmath>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "output_fit.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::OutputFit;

struct Measured {
  std::vector<OutputFit> fits;   // one per record
  double R_mean() const { return Mean([](const OutputFit& f) { return f.R; }); }
  double Q_mean() const { return Mean([](const OutputFit& f) { return f.Q; }); }
  // GLS SE of the mean: sqrt(sum SE_k^2) / K.
  double R_se() const { return std::sqrt(Mean([](const OutputFit& f) { return f.R_se * f.R_se; }) / K()); }
  double Q_se() const { return std::sqrt(Mean([](const OutputFit& f) { return f.Q_se * f.Q_se; }) / K()); }
  // Empirical SE of the mean: sd / sqrt(K).
  double R_se_emp() const { return EmpiricalSe([](const OutputFit& f) { return f.R; }); }
  double Q_se_emp() const { return EmpiricalSe([](const OutputFit& f) { return f.Q; }); }
  double K() const { return static_cast<double>(fits.size()); }
  template <typename F>
  double Mean(F f) const {
    double s = 0;
    for (const OutputFit& x : fits) s += f(x);
    return s / K();
  }
  template <typename F>
  double EmpiricalSe(F f) const {
    const double m = Mean(f);
    double ss = 0;
    for (const OutputFit& x : fits) ss += (f(x) - m) * (f(x) - m);
    return std::sqrt(ss / (K() - 1) / K());
  }
};

struct Case {
  std::string label;
  FuserOptions options;
};

class FuserStatisticsTest : public ::testing::Test {
 protected:
  static constexpr Eigen::Index kN = Eigen::Index{1} << 19;
  static constexpr int kRuns = 16;

  static void SetUpTestSuite() {
    const ArrayNoiseModel model = ReferenceSixGyroModel();
    std::vector<Case> cases;
    for (FuserKind k : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc, FuserKind::kOlcPinv,
                        FuserKind::kOlcRegularized}) {
      Case c;
      c.label = FuserKindName(k);
      c.options.kind = k;
      cases.push_back(c);
    }
    Case ss;
    ss.label = "kalman-ss";
    ss.options.kind = FuserKind::kKalman;
    ss.options.kalman_steady_state = true;
    cases.push_back(ss);
    Case tv;
    tv.label = "kalman";
    tv.options.kind = FuserKind::kKalman;
    cases.push_back(tv);
    testing::OutputFitter fitter(kN, model.sample_period_s());
    results_ = new std::map<std::string, Measured>();
    predicted_ = new std::map<std::string, PredictedNoise>();
    Eigen::MatrixXd y(6, kN);
    Eigen::MatrixXd outputs(static_cast<Eigen::Index>(cases.size()), kN);
    std::int64_t min_m = 0;
    {
      FuserOptions kopt;
      kopt.kind = FuserKind::kKalman;
      auto kf = KalmanFuser::Create(kopt, model);
      ASSERT_TRUE(kf.ok());
      min_m = static_cast<std::int64_t>(std::ceil(4 * (*kf)->full_steady_state().slowest_time_constant_s /
                                                  model.sample_period_s()));
      std::cout << "KF slowest time constant " << (*kf)->full_steady_state().slowest_time_constant_s
                << " s; long-tau fits use m >= " << min_m << "\n";
    }
    for (int run = 0; run < kRuns; ++run) {
      const Eigen::Index n_cases = static_cast<Eigen::Index>(cases.size());
      SimulatorOptions so;
      so.seed = 1000 + static_cast<std::uint64_t>(run);
      auto sim = ArraySimulator::Create(model, so);
      ASSERT_TRUE(sim.ok());
      sim->Generate(y);
      for (Eigen::Index c = 0; c < n_cases; ++c) {
        auto f = MakeFuser(cases[c].options, model);
        ASSERT_TRUE(f.ok()) << f.status().ToString();
        FuseBatch out;
        ASSERT_TRUE((*f)->UpdateBatch(0.0, y, &out).ok());
        outputs.row(c) = out.rate_rad_s.transpose();
        (*predicted_)[cases[c].label] = (*f)->Predicted();
      }
      const std::vector<OutputFit> fits = fitter.Fit(outputs.topRows(n_cases));
      ASSERT_EQ(fits.size(), static_cast<size_t>(n_cases));
      // The KF output's long-tau drift: scales beyond 4 slowest filter time constants (kalman_fuser.h).
      const std::vector<OutputFit> slow = fitter.Fit(outputs.topRows(n_cases), min_m);
      for (Eigen::Index c = 0; c < n_cases; ++c) {
        for (const auto& [label, fit] : {std::make_pair(cases[c].label, fits[c]),
                                         std::make_pair(cases[c].label + "@long", slow[c])}) {
          (*results_)[label].fits.push_back(fit);
        }
      }
    }
    for (const auto& [name, m] : *results_) {
      const std::string base = name.substr(0, name.find('@'));
      const PredictedNoise& p = (*predicted_)[base];
      std::cout << name << ": R " << m.R_mean() << " +- " << m.R_se() << " (emp " << m.R_se_emp() << "; predicted "
                << p.arw_psd_rad2_per_s << "), Q " << m.Q_mean() << " +- " << m.Q_se() << " (emp " << m.Q_se_emp()
                << "; predicted " << p.rrw_psd_rad2_per_s3 << ")\n";
    }
  }
  static void TearDownTestSuite() {
    delete results_;
    delete predicted_;
  }

  static std::map<std::string, Measured>* results_;
  static std::map<std::string, PredictedNoise>* predicted_;
  friend const Measured& Get(const std::string& name);
  friend const PredictedNoise& Predicted(const std::string& name);
};
std::map<std::string, Measured>* FuserStatisticsTest::results_ = nullptr;
std::map<std::string, PredictedNoise>* FuserStatisticsTest::predicted_ = nullptr;
const Measured& Get(const std::string& name) { return FuserStatisticsTest::results_->at(name); }
const PredictedNoise& Predicted(const std::string& name) { return FuserStatisticsTest::predicted_->at(name); }

// Methods 1-3 of the §8 table and the two OLC variants: the measured R and Q of each static combiner
// equal its own Predicted() c'Rc and c'Qc (within 4 GLS SE), and the predictions equal the table.
void CheckStaticCombinersMatchPrediction() {
  // MATH.md §8 (T = 1 s: per-sample and PSD values coincide), 7 digits.
  const std::map<std::string, std::pair<double, double>> table = {{"average", {3.004630e-08, 2.465444e-14}},
                                                                  {"diagonal", {6.933611e-08, 8.238758e-15}},
                                                                  {"olc", {1.038312e-07, 5.793185e-15}}};
  for (const auto& [name, rq] : table) {
    EXPECT_NEAR(Predicted(name).arw_psd_rad2_per_s, rq.first, 5e-7 * rq.first) << name;
    EXPECT_NEAR(Predicted(name).rrw_psd_rad2_per_s3, rq.second, 5e-7 * rq.second) << name;
  }
  for (const std::string name : {"average", "diagonal", "olc", "olc-pinv", "olc-reg"}) {
    const Measured& m = Get(name);
    const PredictedNoise& p = Predicted(name);
    EXPECT_NEAR(m.R_mean(), p.arw_psd_rad2_per_s, 4 * m.R_se()) << name;
    EXPECT_NEAR(m.Q_mean(), p.rrw_psd_rad2_per_s3, 4 * m.Q_se()) << name;
    // The long-tau fit of a white + random-walk output agrees too (a check of the fit itself).
    EXPECT_NEAR(Get(name + "@long").Q_mean(), p.rrw_psd_rad2_per_s3, 4 * Get(name + "@long").Q_se()) << name;
  }
}

void CheckOlcDriftIs4Point26TimesLowerThanAverage() {
  const Measured& a = Get("average");
  const Measured& o = Get("olc");
  ASSERT_EQ(a.fits.size(), o.fits.size());
  const double K = a.K();
  std::vector<double> l;
  for (size_t k = 0; k < a.fits.size(); ++k) {
    const OutputFit& fa = a.fits[k];
    const OutputFit& fo = o.fits[k];
    ASSERT_GT(fa.Q, 0.0);
    ASSERT_GT(fo.Q, 0.0);
    l.push_back(std::log(fa.Q / fo.Q) + 0.5 * (std::pow(fa.Q_se / fa.Q, 2) - std::pow(fo.Q_se / fo.Q, 2)));
  }
  double mean = 0, ss = 0;
  for (double v : l) mean += v / K;
  for (double v : l) ss += (v - mean) * (v - mean);
  const double se = std::sqrt(ss / (K - 1) / K);
  const double expect = std::log(Predicted("average").rrw_psd_rad2_per_s3 / Predicted("olc").rrw_psd_rad2_per_s3);
  std::cout << "paired drift ratio average / olc = exp(" << mean << " +- " << se << ") = " << std::exp(mean)
            << " (predicted " << std::exp(expect) << "; unpaired delta-method SE of the ratio of means would be "
            << (a.Q_mean() / o.Q_mean()) * std::hypot(a.Q_se() / a.Q_mean(), o.Q_se() / o.Q_mean()) << ")\n";
  EXPECT_NEAR(std::exp(expect), 4.26, 0.005);
  EXPECT_NEAR(mean, expect, 4 * se);
}

// MATH.md §7: the KF's drift equals OLC's, its ARW is its own Nyquist-level prediction (near
// 1/(1'R^-1 1)), far below OLC's c'Rc. ARW from the fit over every scale (the short scales carry it);
// drift from the long-tau fit, since over all scales the step of the output's white level (R^-1
// weighting below the filter's slowest time constant, OLC's c'Rc above it) is read as extra drift by
// a two-term fit. Empirical SEs (t with 15 dof, see the top of the file).
void CheckKalmanReachesBothBounds() {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double q_bound = *model.DriftBound();
  const double r_bound = *model.ArwBound();
  for (const std::string name : {"kalman", "kalman-ss"}) {
    const Measured& k = Get(name);
    const Measured& slow = Get(name + "@long");
    const PredictedNoise& p = Predicted(name);
    EXPECT_NEAR(slow.Q_mean(), p.rrw_psd_rad2_per_s3, 4 * slow.Q_se_emp()) << name;
    EXPECT_NEAR(k.R_mean(), p.arw_psd_rad2_per_s, 4 * k.R_se_emp()) << name;
    EXPECT_LT(k.R_mean(), 0.5 * Get("olc").R_mean()) << name;
    // The filter's own prediction of both against the bounds (closed forms; kalman_fuser_test checks them
    // tightly): the drift is (1/q_w + 1'Q^-1 1)^-1 = the OLC bound to 5e-12 at the default q_w, the
    // Nyquist-level ARW is within 1e-3 of 1/(1'R^-1 1).
    EXPECT_NEAR(p.rrw_psd_rad2_per_s3, q_bound, 1e-9 * q_bound);
    EXPECT_NEAR(p.arw_psd_rad2_per_s, r_bound, 1e-3 * r_bound);
  }
}

// One test, so that ctest (one process per test) simulates and fits the records once.
TEST_F(FuserStatisticsTest, EveryFuserOnReferenceArray) {
  {
    SCOPED_TRACE("static combiners against their predictions and the MATH.md §8 table");
    CheckStaticCombinersMatchPrediction();
  }
  {
    SCOPED_TRACE("drift ratio average / OLC");
    CheckOlcDriftIs4Point26TimesLowerThanAverage();
  }
  {
    SCOPED_TRACE("Kalman filter against both bounds");
    CheckKalmanReachesBothBounds();
  }
}

}  // namespace
}  // namespace vgyro
