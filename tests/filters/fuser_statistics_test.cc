// Every fuser on simulated records of the MATH.md §8 reference array, its output analysed with the
// Allan statistics (output_fit.h): measured R and Q against each fuser's prediction, the §8 table,
// the Kalman filter against OLC and the ARW bound.
//
// Tolerances: K independent records (fixed seeds) of N = 2^20 samples; each fit gives (R, Q) and a GLS
// standard error; the K estimates are averaged and compared with |mean - predicted| <= 4 SE_mean,
// SE_mean = sqrt(sum SE_k^2) / K. For a Gaussian estimator the false-alarm rate of one such check is
// 6e-5. The ratio Q_avg / Q_olc gets the delta-method SE r sqrt((SE_a/Q_a)^2 + (SE_o/Q_o)^2), which
// ignores the (positive) correlation of the two estimates on the same record and so overstates it.
#include <cmath>
#include <iostream>
#include <map>
#include <memory>
#include <string>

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
  double R = 0, Q = 0, R_se2 = 0, Q_se2 = 0;
  int runs = 0;
  double R_mean() const { return R / runs; }
  double Q_mean() const { return Q / runs; }
  double R_se() const { return std::sqrt(R_se2) / runs; }
  double Q_se() const { return std::sqrt(Q_se2) / runs; }
};

struct Case {
  std::string label;
  FuserOptions options;
};

class FuserStatisticsTest : public ::testing::Test {
 protected:
  static constexpr Eigen::Index kN = Eigen::Index{1} << 20;
  static constexpr int kRuns = 3;

  static void SetUpTestSuite() {
    const ArrayNoiseModel model = ReferenceSixGyroModel();
    std::vector<Case> cases;
    for (FuserKind k : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc}) {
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
      // The time-varying KF (the slow one) on the first record only.
      const Eigen::Index n_cases = static_cast<Eigen::Index>(run == 0 ? cases.size() : cases.size() - 1);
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
          Measured& m = (*results_)[label];
          m.R += fit.R;
          m.Q += fit.Q;
          m.R_se2 += fit.R_se * fit.R_se;
          m.Q_se2 += fit.Q_se * fit.Q_se;
          ++m.runs;
        }
      }
    }
    for (const auto& [name, m] : *results_) {
      const PredictedNoise& p = (*predicted_)[name];
      std::cout << name << ": R " << m.R_mean() << " +- " << m.R_se() << " (predicted " << p.arw_psd_rad2_per_s
                << "), Q " << m.Q_mean() << " +- " << m.Q_se() << " (predicted " << p.rrw_psd_rad2_per_s3 << ")\n";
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

// Methods 1-3 of the §8 table: the measured R and Q of each static combiner equal c'Rc and c'Qc.
void CheckStaticCombinersMatchTable() {
  // MATH.md §8 (T = 1 s: per-sample and PSD values coincide).
  const std::map<std::string, std::pair<double, double>> table = {{"average", {3.004630e-08, 2.465444e-14}},
                                                                  {"diagonal", {6.933611e-08, 8.238758e-15}},
                                                                  {"olc", {1.038312e-07, 5.793185e-15}}};
  for (const auto& [name, rq] : table) {
    const Measured& m = Get(name);
    EXPECT_NEAR(m.R_mean(), rq.first, 4 * m.R_se()) << name;
    EXPECT_NEAR(m.Q_mean(), rq.second, 4 * m.Q_se()) << name;
    // The long-tau fit of a white + random-walk output agrees too (a check of the fit itself).
    EXPECT_NEAR(Get(name + "@long").Q_mean(), rq.second, 4 * Get(name + "@long").Q_se()) << name;
  }
}

void CheckOlcDriftIs4Point26TimesLowerThanAverage() {
  const Measured& a = Get("average");
  const Measured& o = Get("olc");
  const double ratio = a.Q_mean() / o.Q_mean();
  const double se = ratio * std::hypot(a.Q_se() / a.Q_mean(), o.Q_se() / o.Q_mean());
  std::cout << "measured drift ratio average / olc = " << ratio << " +- " << se << "\n";
  EXPECT_NEAR(ratio, 4.26, 4 * se);
}

// MATH.md §7: the KF's drift equals OLC's, its ARW is near 1/(1'R^-1 1), far below OLC's c'Rc.
// ARW from the fit over every scale (the short scales carry it); drift from the long-tau fit, since
// over all scales the step of the output's white level (R^-1 weighting below the filter's slowest
// time constant, OLC's c'Rc above it) is read as extra drift by a two-term fit.
void CheckKalmanReachesBothBounds() {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double q_bound = *model.DriftBound();
  const double r_bound = *model.ArwBound();
  for (const std::string name : {"kalman", "kalman-ss"}) {
    const Measured& k = Get(name);
    const Measured& slow = Get(name + "@long");
    EXPECT_NEAR(slow.Q_mean(), q_bound, 4 * slow.Q_se()) << name;
    EXPECT_NEAR(k.R_mean(), r_bound, 0.10 * r_bound) << name;
    EXPECT_LT(k.R_mean(), 0.5 * Get("olc").R_mean()) << name;
    // The filter's own prediction of both.
    EXPECT_NEAR(Predicted(name).rrw_psd_rad2_per_s3, q_bound, 1e-6 * q_bound);
    EXPECT_NEAR(Predicted(name).arw_psd_rad2_per_s, r_bound, 0.10 * r_bound);
  }
}

// One test, so that ctest (one process per test) simulates and fits the records once.
TEST_F(FuserStatisticsTest, EveryFuserOnReferenceArray) {
  {
    SCOPED_TRACE("Methods 1-3 of the MATH.md §8 table");
    CheckStaticCombinersMatchTable();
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
