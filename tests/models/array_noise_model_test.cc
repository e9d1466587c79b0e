#include "vgyro/models/array_noise_model.h"

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

TEST(ArrayNoiseModel, ReferenceBoundsMatchMathTable) {
  // MATH.md §8 theory table: 1/(1'Q_d^-1 1) = 5.793185e-15, 1/(1'R_d^-1 1) = 2.586898e-08 (T = 1 s).
  const ArrayNoiseModel m = ReferenceSixGyroModel();
  ASSERT_TRUE(m.DriftBound().ok());
  EXPECT_NEAR(*m.DriftBound() / 5.793185e-15, 1.0, 1e-6);
  EXPECT_NEAR(*m.ArwBound() / 2.586898e-08, 1.0, 1e-6);
  const Eigen::VectorXd avg = Eigen::VectorXd::Constant(6, 1.0 / 6.0);
  EXPECT_NEAR(avg.dot(m.Q_per_sample() * avg) / 2.465444e-14, 1.0, 1e-6);
  EXPECT_NEAR(avg.dot(m.R_per_sample() * avg) / 3.004630e-08, 1.0, 1e-6);
}

TEST(ArrayNoiseModel, RejectsBadMatrices) {
  Eigen::MatrixXd R = Eigen::MatrixXd::Identity(2, 2), Q = Eigen::MatrixXd::Identity(2, 2);
  EXPECT_EQ(ArrayNoiseModel::Create(0.0, R, Q).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ArrayNoiseModel::Create(1.0, R, Eigen::MatrixXd::Identity(3, 3)).status().code(),
            StatusCode::kInvalidArgument);
  Eigen::MatrixXd asym = Q;
  asym(0, 1) = 0.5;
  auto s = ArrayNoiseModel::Create(1.0, R, asym);
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("not symmetric"), std::string::npos);
  Eigen::MatrixXd indef(2, 2);
  indef << 1, 2, 2, 1;
  auto p = ArrayNoiseModel::Create(1.0, R, indef);
  EXPECT_EQ(p.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(p.status().message().find("positive semidefinite"), std::string::npos);
  auto u = ArrayNoiseModel::CreateUnchecked(1.0, R, indef);
  ASSERT_TRUE(u.ok());
  EXPECT_FALSE(u->is_psd());
  Eigen::MatrixXd nan = Q;
  nan(1, 1) = std::nan("");
  EXPECT_EQ(ArrayNoiseModel::Create(1.0, R, nan).status().code(), StatusCode::kInvalidArgument);
}

TEST(ModelIo, JsonRoundTripIsExact) {
  ArrayNoiseModel m = ReferenceSixGyroModel();
  ModelFitInfo fit;
  fit.method = "joint";
  fit.iterations = 3;
  fit.stderr_by_param["Q_rad2_per_s3[0][0]"] = 1e-20;
  m.set_fit_info(fit);
  auto back = ModelFromJson(ModelToJson(m), "roundtrip");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EIGEN_NEAR(back->R_rad2_per_s(), m.R_rad2_per_s(), 0.0, 0.0);
  EXPECT_EIGEN_NEAR(back->Q_rad2_per_s3(), m.Q_rad2_per_s3(), 0.0, 0.0);
  EXPECT_EQ(back->gyro_names(), m.gyro_names());
  EXPECT_EQ(back->fit_info().method, "joint");
  EXPECT_EQ(back->fit_info().stderr_by_param.at("Q_rad2_per_s3[0][0]"), 1e-20);
}

// What the data do not support travels with the model file, and fuse/compare refuse on it (OverrideFlags).
TEST(ModelIo, UnsupportedFindingsRoundTripAsOverrideFlags) {
  ArrayNoiseModel m = ReferenceSixGyroModel();
  ModelFitInfo fit;
  fit.method = "joint";
  EXPECT_TRUE(fit.OverrideFlags().empty());
  fit.adequacy_error = "adequacy: generalized eigenproblem failed";
  for (int i = 0; i < m.num_gyros(); ++i) {
    GyroIdentification gi;
    gi.gyro = m.gyro_names()[static_cast<size_t>(i)];
    if (i == 2) {
      gi.arw = false;
      gi.arw_upper_bound_deg_per_sqrt_h = 2.75;
      gi.arw_reason = "the white-noise variance is not above 2 standard errors";
    }
    fit.identified.push_back(gi);
  }
  m.set_fit_info(fit);
  auto back = ModelFromJson(ModelToJson(m), "roundtrip");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const ModelFitInfo& b = back->fit_info();
  EXPECT_EQ(b.adequacy_error, fit.adequacy_error);
  ASSERT_EQ(b.identified.size(), fit.identified.size());
  EXPECT_FALSE(b.identified[2].arw);
  EXPECT_EQ(b.identified[2].arw_upper_bound_deg_per_sqrt_h, 2.75);
  EXPECT_EQ(b.identified[2].arw_reason, fit.identified[2].arw_reason);
  EXPECT_TRUE(b.identified[1].arw);
  EXPECT_EQ(b.OverrideFlags(), (std::vector<std::string>{"adequacy-not-assessed", "arw-not-identified"}));
  EXPECT_TRUE(b.NeedsOverride());
}

// The RRW bound is written under one unit-suffix spelling (_per_h_per_sqrt_h, as everywhere else) and,
// for files read by older tools, under its first one (_per_h_sqrt_h); a file with only the first is read.
TEST(ModelIo, RrwBoundKeepsItsFirstKeySpelling) {
  ArrayNoiseModel m = ReferenceSixGyroModel();
  ModelFitInfo fit;
  fit.method = "joint";
  for (int i = 0; i < m.num_gyros(); ++i) {
    GyroIdentification gi;
    gi.gyro = m.gyro_names()[static_cast<size_t>(i)];
    gi.rrw = i != 1;
    if (i == 1) gi.rrw_upper_bound_deg_per_h_per_sqrt_h = 4.5;
    fit.identified.push_back(gi);
  }
  m.set_fit_info(fit);
  std::string text = ModelToJson(m);
  EXPECT_NE(text.find("\"rrw_upper_bound_deg_per_h_per_sqrt_h\": 4.5"), std::string::npos);
  const std::string old_key = "\"rrw_upper_bound_deg_per_h_sqrt_h\": 4.5";
  ASSERT_NE(text.find(old_key), std::string::npos);
  auto back = ModelFromJson(text, "both");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->fit_info().identified[1].rrw_upper_bound_deg_per_h_per_sqrt_h, 4.5);
  // Only the first spelling (an older file), with another value to tell them apart.
  const std::string new_key = "\"rrw_upper_bound_deg_per_h_per_sqrt_h\": 4.5,";
  const size_t at = text.find(new_key);
  ASSERT_NE(at, std::string::npos);
  text.erase(at, new_key.size());
  text.replace(text.find(old_key), old_key.size(), "\"rrw_upper_bound_deg_per_h_sqrt_h\": 6.25");
  auto old = ModelFromJson(text, "old");
  ASSERT_TRUE(old.ok()) << old.status().ToString();
  EXPECT_EQ(old->fit_info().identified[1].rrw_upper_bound_deg_per_h_per_sqrt_h, 6.25);
}

// fit.adequacy.biased_scales_kept (scales the screen found biased but the fit used) survives a round trip; a file
// without the key (written before it existed) reads as 0.
TEST(ModelIo, BiasedScalesKeptRoundTrips) {
  ArrayNoiseModel m = ReferenceSixGyroModel();
  ModelFitInfo fit;
  fit.method = "joint";
  fit.adequacy.computed = true;
  fit.adequacy.verdict = "misfit";
  fit.adequacy.biased_scales_kept = 7;
  for (const std::string& name : m.gyro_names()) {
    GyroIdentification gi;
    gi.gyro = name;
    gi.arw_biased = name == m.gyro_names()[2];
    if (gi.arw_biased) gi.arw_bias_reason = "a line at 11.5 Hz";
    fit.identified.push_back(gi);
  }
  m.set_fit_info(fit);
  std::string text = ModelToJson(m);
  auto back = ModelFromJson(text, "kept");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->fit_info().adequacy.biased_scales_kept, 7);
  ASSERT_EQ(back->fit_info().identified.size(), 6u);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(back->fit_info().identified[i].arw_biased, i == 2) << i;
  EXPECT_EQ(back->fit_info().identified[2].arw_bias_reason, "a line at 11.5 Hz");
  const std::string key = "\"biased_scales_kept\": 7,";
  const size_t at = text.find(key);
  ASSERT_NE(at, std::string::npos) << text;
  text.erase(at, key.size());
  auto old = ModelFromJson(text, "old");
  ASSERT_TRUE(old.ok()) << old.status().ToString();
  EXPECT_EQ(old->fit_info().adequacy.biased_scales_kept, 0);
}

TEST(ModelIo, ErrorsNameTheFileAndKey) {
  auto a = ModelFromJson("{\"format\": \"vgyro-model\", \"version\": 1, \"sample_period_s\": 1}", "m.json");
  EXPECT_EQ(a.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(a.status().message().find("m.json: missing key \"R_rad2_per_s\""), std::string::npos);
  auto b = ModelFromJson("{not json", "bad.json");
  EXPECT_NE(b.status().message().find("bad.json: not valid JSON"), std::string::npos);
  auto c = ModelFromJson(
      "{\"format\": \"vgyro-model\", \"version\": 1, \"sample_period_s\": 1, \"R_rad2_per_s\": [[1,0],[0,1]],"
      " \"Q_rad2_per_s3\": [[1,2],[2,1]]}",
      "np.json");
  EXPECT_EQ(c.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(c.status().message().find("np.json: Q_rad2_per_s3 is not positive semidefinite"), std::string::npos);
  EXPECT_EQ(LoadModel("/nonexistent/x.json").status().code(), StatusCode::kNotFound);
}

TEST(Theory, AllanCovarianceMean) {
  const ArrayNoiseModel m = ReferenceSixGyroModel();
  const double mm = 64;
  const Eigen::MatrixXd ac = TheoreticalAllanCovariance(m, mm);
  EXPECT_EIGEN_NEAR(ac, Eigen::MatrixXd(m.R_per_sample() / mm + m.Q_per_sample() * mm / 3.0), 1e-14, 0.0);
}

}  // namespace
}  // namespace vgyro
