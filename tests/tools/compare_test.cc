// `vgyro compare` end to end on a simulated record: the JSON schema of INTERFACES.md, stdin/stdout "-",
// and the measured noise of each fused output against its true noise (the record's model, not the one
// the fusers were designed on) within the reported standard errors.
#include <cmath>
#include <cstdio>
#include <set>
#include <string>

#include <Eigen/LU>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tool_test_util.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

using testing::ReadFile;
using testing::RunVgyro;
using testing::TempDir;

class CompareCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir("data");
    ASSERT_TRUE(SaveModel(ReferenceSixGyroModel(), dir_ + "/m.json").ok());
    // 2^17 epochs: the average's Allan minimum is near m0 = sqrt(3 R_d / Q_d) ~ 1900, so the octave
    // scales reach well beyond it and the random walk is identified.
    const auto r = RunVgyro("simulate --model " + dir_ + "/m.json --samples 131072 --seed 7 -q -o " + dir_ + "/rec.bin",
                            dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  std::string dir_;
};

// The record comes from the truth (the §8 array); the fusers are designed on a different model M (R
// rescaled per gyro, Q's correlations halved), so the three columns of the report are computed from
// different matrices and can disagree:
//   predicted = c'R_M c, c'Q_M c;  true = c'R_T c, c'Q_T c (c designed on M; recomputed here from the
//   weights in the JSON and both matrices, to 1e-12);  measured = the Allan fit of the fused output,
//   which must estimate the TRUE noise: |measured - true| <= 4 SE (two-sided, p ~ 6e-5 per check for a
//   Gaussian estimate) for R and for Q of every static fuser. The measured Q is far from the predicted
//   one for some fusers (the check would fail had the code measured the prediction).
TEST_F(CompareCli, JsonSchemaAndConsistency) {
  const ArrayNoiseModel truth = ReferenceSixGyroModel();
  Eigen::MatrixXd R_m = truth.R_rad2_per_s();
  const double r_scale[6] = {1.0, 2.0, 0.5, 1.0, 1.5, 1.0};
  for (int i = 0; i < 6; ++i) R_m(i, i) *= r_scale[i];
  Eigen::MatrixXd Q_m = 0.5 * truth.Q_rad2_per_s3();
  Q_m.diagonal() = truth.Q_rad2_per_s3().diagonal();   // convex mix of two PSD matrices: PSD
  auto design = ArrayNoiseModel::Create(truth.sample_period_s(), R_m, Q_m, truth.gyro_names());
  ASSERT_TRUE(design.ok()) << design.status().ToString();
  ASSERT_TRUE(SaveModel(*design, dir_ + "/design.json").ok());
  const auto r = RunVgyro("compare " + dir_ + "/rec.bin --model " + dir_ + "/design.json --truth " + dir_ +
                              "/m.json --json " + dir_ + "/cmp.json -q",
                          dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("olc"), std::string::npos) << r.out;  // the table
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/cmp.json"));
  ASSERT_TRUE(j.contains("fusers") && j["fusers"].is_array());
  ASSERT_TRUE(j.contains("bounds"));
  ASSERT_TRUE(j.contains("true_bounds"));
  // MATH.md §8 (T = 1 s, so per-sample = PSD): true bounds 2.586898e-08 and 5.793185e-15, to half a
  // unit in their 7th digit; the design model's bounds recomputed here.
  EXPECT_NEAR(j["true_bounds"]["R_rad2_per_s"].get<double>(), 2.586898e-08, 0.5e-14);
  EXPECT_NEAR(j["true_bounds"]["Q_rad2_per_s3"].get<double>(), 5.793185e-15, 0.5e-21);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(6);
  const double r_bound_m = 1.0 / ones.dot(R_m.fullPivLu().solve(ones));
  const double q_bound_m = 1.0 / ones.dot(Q_m.fullPivLu().solve(ones));
  EXPECT_NEAR(j["bounds"]["R_rad2_per_s"].get<double>(), r_bound_m, 1e-12 * r_bound_m);
  EXPECT_NEAR(j["bounds"]["Q_rad2_per_s3"].get<double>(), q_bound_m, 1e-12 * q_bound_m);
  std::set<std::string> names;
  int far_from_prediction = 0;
  for (const auto& f : j["fusers"]) {
    const std::string name = f["name"].get<std::string>();
    names.insert(name);
    for (const char* k : {"predicted", "measured"}) {
      ASSERT_TRUE(f.contains(k)) << name;
      EXPECT_TRUE(f[k]["R_rad2_per_s"].is_number()) << name;
      EXPECT_TRUE(f[k]["Q_rad2_per_s3"].is_number()) << name;
    }
    ASSERT_TRUE(f["measured"]["R_stderr"].is_number()) << name;
    ASSERT_TRUE(f["measured"]["Q_stderr"].is_number()) << name;
    const double rm = f["measured"]["R_rad2_per_s"].get<double>();
    const double rs = f["measured"]["R_stderr"].get<double>();
    const double qm = f["measured"]["Q_rad2_per_s3"].get<double>();
    const double qs = f["measured"]["Q_stderr"].get<double>();
    EXPECT_GT(rs, 0) << name;
    if (name == "kalman") continue;   // no static weights: its true noise is not evaluated under T
    ASSERT_TRUE(f.contains("weights")) << name;
    ASSERT_EQ(f["weights"].size(), 6u) << name;
    Eigen::VectorXd c(6);
    for (int i = 0; i < 6; ++i) c(i) = f["weights"][i].get<double>();
    EXPECT_NEAR(c.sum(), 1.0, 1e-12) << name;
    const double rp = c.dot(R_m * c), qp = c.dot(Q_m * c);
    const double rt = c.dot(truth.R_rad2_per_s() * c), qt = c.dot(truth.Q_rad2_per_s3() * c);
    EXPECT_NEAR(f["predicted"]["R_rad2_per_s"].get<double>(), rp, 1e-12 * rp) << name;
    EXPECT_NEAR(f["predicted"]["Q_rad2_per_s3"].get<double>(), qp, 1e-12 * qp) << name;
    ASSERT_TRUE(f.contains("true")) << name;
    EXPECT_NEAR(f["true"]["R_rad2_per_s"].get<double>(), rt, 1e-12 * rt) << name;
    EXPECT_NEAR(f["true"]["Q_rad2_per_s3"].get<double>(), qt, 1e-12 * qt) << name;
    // The measurement estimates the truth.
    EXPECT_NEAR(rm, rt, 4 * rs) << name;
    ASSERT_TRUE(f["measured"]["Q_identified"].get<bool>()) << name;
    EXPECT_GT(qs, 0) << name;
    EXPECT_NEAR(qm, qt, 4 * qs) << name;
    if (std::abs(rp - rt) > 4 * rs || std::abs(qp - qt) > 4 * qs) ++far_from_prediction;
    std::printf("%-9s R measured %.4e +- %.1e true %.4e predicted %.4e | Q measured %.4e +- %.1e true %.4e "
                "predicted %.4e\n",
                name.c_str(), rm, rs, rt, rp, qm, qs, qt, qp);
  }
  for (const char* n : {"average", "diagonal", "olc", "kalman"}) EXPECT_EQ(names.count(n), 1u) << n;
  // Timing (wall clock, s): every fuser's fuse_time_s > 0 (131072 epochs cannot fuse in zero time), and the
  // whole comparison's wall_time_s covers them all (the fusing runs inside it, one fuser after another).
  ASSERT_TRUE(j.contains("wall_time_s") && j["wall_time_s"].is_number());
  double fuse_sum_s = 0.0;
  for (const auto& f : j["fusers"]) {
    ASSERT_TRUE(f.contains("fuse_time_s") && f["fuse_time_s"].is_number()) << f["name"];
    EXPECT_GT(f["fuse_time_s"].get<double>(), 0.0) << f["name"];
    fuse_sum_s += f["fuse_time_s"].get<double>();
  }
  EXPECT_GE(j["wall_time_s"].get<double>(), fuse_sum_s);
  // The design model is wrong enough that the prediction is distinguishable from the truth somewhere.
  EXPECT_GT(far_from_prediction, 0);
  for (const auto& f : j["fusers"]) {
    // The average's weights do not depend on the model: its true noise is the §8 table's, 7 digits.
    if (f["name"] == "average") {
      EXPECT_NEAR(f["true"]["Q_rad2_per_s3"].get<double>(), 2.465444e-14, 0.5e-20);
      EXPECT_NEAR(f["true"]["R_rad2_per_s"].get<double>(), 3.004630e-08, 0.5e-14);
    }
  }
}

// Designed on the truth itself: the predicted OLC noise and weights are the §8 table's (its precision:
// 7 digits for the drifts, 4 decimals for the weights).
TEST_F(CompareCli, DesignedOnTheTruthReproducesTheTable) {
  const auto r = RunVgyro("compare " + dir_ + "/rec.bin --model " + dir_ + "/m.json --fusers average,olc --json " +
                              dir_ + "/cmp.json -q",
                          dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/cmp.json"));
  EXPECT_NEAR(j["bounds"]["R_rad2_per_s"].get<double>(), 2.586898e-08, 0.5e-14);
  EXPECT_NEAR(j["bounds"]["Q_rad2_per_s3"].get<double>(), 5.793185e-15, 0.5e-21);
  int seen = 0;
  for (const auto& f : j["fusers"]) {
    if (f["name"] == "olc") {
      ++seen;
      EXPECT_NEAR(f["predicted"]["Q_rad2_per_s3"].get<double>(), 5.793185e-15, 0.5e-21);
      EXPECT_NEAR(f["predicted"]["R_rad2_per_s"].get<double>(), 1.038312e-07, 0.5e-13);
      const double ref[6] = {0.5600, 0.1196, -0.0145, -0.0039, 0.3480, -0.0092};
      for (int i = 0; i < 6; ++i) EXPECT_NEAR(f["weights"][i].get<double>(), ref[i], 0.5e-4) << i;
      EXPECT_NEAR(f["drift_gain_over_average"]["predicted"].get<double>(), 2.465444e-14 / 5.793185e-15, 1e-6);
    }
    if (f["name"] == "average") {
      ++seen;
      EXPECT_NEAR(f["predicted"]["Q_rad2_per_s3"].get<double>(), 2.465444e-14, 0.5e-20);
      EXPECT_NEAR(f["predicted"]["R_rad2_per_s"].get<double>(), 3.004630e-08, 0.5e-14);
    }
  }
  EXPECT_EQ(seen, 2);
}

TEST_F(CompareCli, StdinAndStdout) {
  // CSV through a pipe into "-", JSON to "-" (stdout), the table then on stderr.
  auto r = RunVgyro("simulate --model " + dir_ + "/m.json --samples 8192 --seed 2 -q -o - | " + std::string(VGYRO_EXE) +
                        " compare - --model " + dir_ + "/m.json --fusers average,olc --json - -q",
                    dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["fusers"].size(), 2u);
  EXPECT_EQ(j["fusers"][0]["name"], "average");
  EXPECT_EQ(j["fusers"][1]["name"], "olc");
  EXPECT_NE(r.err.find("average"), std::string::npos);
}

}  // namespace
}  // namespace vgyro
