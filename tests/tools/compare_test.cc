// `vgyro compare` end to end on a simulated record: the JSON schema of INTERFACES.md, stdin/stdout "-",
// and measured noise consistent with the prediction within the reported standard errors.
#include <cmath>
#include <set>
#include <string>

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

TEST_F(CompareCli, JsonSchemaAndConsistency) {
  const auto r = RunVgyro("compare " + dir_ + "/rec.bin --model " + dir_ + "/m.json --truth " + dir_ + "/m.json --json " +
                              dir_ + "/cmp.json -q",
                          dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("olc"), std::string::npos) << r.out;  // the table
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/cmp.json"));
  ASSERT_TRUE(j.contains("fusers") && j["fusers"].is_array());
  ASSERT_TRUE(j.contains("bounds"));
  const double r_bound = j["bounds"]["R_rad2_per_s"].get<double>();
  const double q_bound = j["bounds"]["Q_rad2_per_s3"].get<double>();
  // MATH.md §8 (T = 1 s, so per-sample = PSD): bounds 2.586898e-08 and 5.793185e-15.
  EXPECT_NEAR(r_bound, 2.586898e-08, 1e-6 * 2.586898e-08 * 10);
  EXPECT_NEAR(q_bound, 5.793185e-15, 1e-6 * 5.793185e-15 * 10);
  std::set<std::string> names;
  for (const auto& f : j["fusers"]) {
    const std::string name = f["name"].get<std::string>();
    names.insert(name);
    for (const char* k : {"predicted", "measured"}) {
      ASSERT_TRUE(f.contains(k)) << name;
      EXPECT_TRUE(f[k]["R_rad2_per_s"].is_number()) << name;
      EXPECT_TRUE(f[k]["Q_rad2_per_s3"].is_number()) << name;
    }
    EXPECT_TRUE(f["measured"]["R_stderr"].is_number()) << name;
    EXPECT_TRUE(f["measured"]["Q_stderr"].is_number()) << name;
    const double rp = f["predicted"]["R_rad2_per_s"].get<double>();
    const double rm = f["measured"]["R_rad2_per_s"].get<double>();
    const double rs = f["measured"]["R_stderr"].get<double>();
    // The model is the truth: the measured white-noise PSD of each output is an unbiased estimate of
    // the prediction with standard error rs (joint-fit covariance); 4 se two-sided (p ~ 6e-5 each).
    EXPECT_GT(rs, 0) << name;
    EXPECT_NEAR(rm, rp, 4 * rs) << name;
    if (name != "kalman") {
      ASSERT_TRUE(f.contains("weights")) << name;
      ASSERT_EQ(f["weights"].size(), 6u) << name;
      double sum = 0;
      for (const auto& w : f["weights"]) sum += w.get<double>();
      EXPECT_NEAR(sum, 1.0, 1e-12) << name;
      ASSERT_TRUE(f.contains("true")) << name;
      // Designed on the truth: predicted = true exactly.
      EXPECT_NEAR(f["true"]["Q_rad2_per_s3"].get<double>(), f["predicted"]["Q_rad2_per_s3"].get<double>(),
                  1e-12 * f["predicted"]["Q_rad2_per_s3"].get<double>())
          << name;
    }
  }
  for (const char* n : {"average", "diagonal", "olc", "kalman"}) EXPECT_EQ(names.count(n), 1u) << n;
  // MATH.md §8 table: the predicted OLC weights and drifts.
  for (const auto& f : j["fusers"]) {
    if (f["name"] == "olc") {
      EXPECT_NEAR(f["predicted"]["Q_rad2_per_s3"].get<double>(), 5.793185e-15, 1e-6 * 5.793185e-15 * 10);
      EXPECT_NEAR(f["weights"][0].get<double>(), 0.5600, 5e-5);
      EXPECT_NEAR(f["weights"][4].get<double>(), 0.3480, 5e-5);
      EXPECT_NEAR(f["drift_gain_over_average"]["predicted"].get<double>(), 2.465444e-14 / 5.793185e-15, 1e-5);
    }
    if (f["name"] == "average") {
      EXPECT_NEAR(f["predicted"]["Q_rad2_per_s3"].get<double>(), 2.465444e-14, 1e-6 * 2.465444e-14 * 10);
      EXPECT_NEAR(f["predicted"]["R_rad2_per_s"].get<double>(), 3.004630e-08, 1e-6 * 3.004630e-08 * 10);
    }
  }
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
