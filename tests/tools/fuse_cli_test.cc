// `vgyro fuse` end to end: simulate -> fuse; rows equal the library's fuser on the same record; exit codes.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/core/record_io.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/models/model_io.h"

namespace {

namespace fs = std::filesystem;

int RunVgyro(const std::string& args) {
  const std::string cmd = std::string(VGYRO_EXE) + " " + args + " 2>/dev/null";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

struct FusedRow {
  double t, rate, var;
  int used;
  unsigned long long mask;
  std::string status;
};

std::vector<FusedRow> ReadFused(const fs::path& p) {
  std::ifstream f(p);
  std::string line;
  std::getline(f, line);
  EXPECT_EQ(line, "t_s,rate_rad_s,variance_rad2_per_s2,gyros_used,gyros_used_mask,status");
  std::vector<FusedRow> rows;
  while (std::getline(f, line)) {
    std::stringstream ss(line);
    FusedRow r;
    char c;
    ss >> r.t >> c >> r.rate >> c >> r.var >> c >> r.used >> c >> r.mask >> c;
    std::getline(ss, r.status);
    rows.push_back(r);
  }
  return rows;
}

class FuseCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(VGYRO_TEST_TMP) /
           ("vgyro_fuse_cli_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    model_ = (fs::path(VGYRO_SOURCE_DIR) / "docs/examples/six_gyro_model.json").string();
    rec_ = (dir_ / "rec.csv").string();
    ASSERT_EQ(RunVgyro("simulate --model " + model_ + " --samples 5000 --seed 3 -q -o " + rec_), 0);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  std::string model_, rec_;
};

TEST_F(FuseCli, EveryFuserMatchesLibrary) {
  auto model = vgyro::LoadModel(model_);
  ASSERT_TRUE(model.ok());
  auto rec = vgyro::ReadRecord(rec_, {});
  ASSERT_TRUE(rec.ok());
  for (const std::string name : {"average", "diagonal", "olc", "olc-pinv", "olc-reg", "kalman"}) {
    const fs::path out = dir_ / (name + ".csv");
    // Small chunks: the stream is cut in many places and must not notice.
    ASSERT_EQ(RunVgyro("fuse " + rec_ + " --model " + model_ + " --fuser " + name + " --chunk 777 -q -o " +
                       out.string()),
              0)
        << name;
    const std::vector<FusedRow> rows = ReadFused(out);
    ASSERT_EQ(rows.size(), 5000u) << name;
    vgyro::FuserOptions opt;
    opt.kind = *vgyro::ParseFuserKind(name);
    auto f = vgyro::MakeFuser(opt, *model);
    ASSERT_TRUE(f.ok());
    vgyro::FuseBatch lib;
    ASSERT_TRUE((*f)->UpdateBatch(rec->time_s, rec->samples, &lib).ok());
    for (size_t k = 0; k < rows.size(); k += 97) {
      EXPECT_NEAR(rows[k].rate, lib.rate_rad_s(k), 1e-12 * (1 + std::abs(lib.rate_rad_s(k)))) << name << " " << k;
      EXPECT_NEAR(rows[k].var, lib.variance_rad2_per_s2(k), 1e-12 * lib.variance_rad2_per_s2(k)) << name;
      EXPECT_EQ(rows[k].used, 6);
      EXPECT_EQ(rows[k].mask, 63u);
      EXPECT_EQ(rows[k].status, "all");
      EXPECT_NEAR(rows[k].t, rec->time_s(k), 1e-12 * (1 + rec->time_s(k)));
    }
  }
}

// --fuser kalman on a model with Gauss-Markov terms: the states by default (the summary line says so, the
// rows equal the library's kStates filter), --kalman-gm off gives the plain filter (equal to kOff), and a bad
// value is a usage error.
TEST_F(FuseCli, KalmanGaussMarkovStates) {
  auto model = vgyro::LoadModel(model_);
  ASSERT_TRUE(model.ok());
  std::vector<vgyro::ExtraNoiseTerms> t(6);
  t[1].gauss_markov_sigma_rad_s = 1e-4;
  t[1].gauss_markov_tau_s = 50.0;
  t[4].gauss_markov_sigma_rad_s = 5e-5;
  t[4].gauss_markov_tau_s = 200.0;
  model->set_extra_terms(t);
  const std::string gm_model = (dir_ / "gm.json").string();
  ASSERT_TRUE(vgyro::SaveModel(*model, gm_model).ok());
  auto rec = vgyro::ReadRecord(rec_, {});
  ASSERT_TRUE(rec.ok());
  for (const std::string mode : {"states", "off"}) {
    const fs::path out = dir_ / ("k_" + mode + ".csv");
    const fs::path err = dir_ / ("k_" + mode + ".err");
    const std::string cmd = std::string(VGYRO_EXE) + " fuse " + rec_ + " --model " + gm_model + " --fuser kalman" +
                            (mode == "off" ? " --kalman-gm off" : "") + " -o " + out.string() + " 2>" + err.string();
    ASSERT_EQ(std::system(cmd.c_str()), 0) << mode;
    std::ifstream ef(err);
    const std::string text((std::istreambuf_iterator<char>(ef)), std::istreambuf_iterator<char>());
    if (mode == "states") {
      EXPECT_NE(text.find("Gauss-Markov states for g1, g4"), std::string::npos) << text;
    } else {
      EXPECT_NE(text.find("the model's Gauss-Markov terms ignored"), std::string::npos) << text;
    }
    const std::vector<FusedRow> rows = ReadFused(out);
    ASSERT_EQ(rows.size(), 5000u);
    vgyro::FuserOptions opt;
    opt.kind = vgyro::FuserKind::kKalman;
    opt.kalman_gauss_markov = *vgyro::ParseKalmanGaussMarkov(mode);
    auto f = vgyro::MakeFuser(opt, *model);
    ASSERT_TRUE(f.ok());
    vgyro::FuseBatch lib;
    ASSERT_TRUE((*f)->UpdateBatch(rec->time_s, rec->samples, &lib).ok());
    for (size_t k = 0; k < rows.size(); k += 97) {
      EXPECT_NEAR(rows[k].rate, lib.rate_rad_s(k), 1e-12 * (1 + std::abs(lib.rate_rad_s(k)))) << mode << " " << k;
      EXPECT_NEAR(rows[k].var, lib.variance_rad2_per_s2(k), 1e-12 * lib.variance_rad2_per_s2(k)) << mode;
    }
  }
  EXPECT_EQ(RunVgyro("fuse " + rec_ + " --model " + gm_model + " --fuser kalman --kalman-gm on -o " +
                     (dir_ / "x.csv").string()),
            2);
}

// --allow-missing: NaN / empty gyro cells reach the fuser as missing samples (docs/fusion.md): the epoch
// is fused from the gyros present, exactly as the library does it; an epoch with no gyro gives a NaN row
// with status none; every input epoch has its output row. Without the flag the same file is bad input.
TEST_F(FuseCli, MissingSamplesWithAllowMissing) {
  auto model = vgyro::LoadModel(model_);
  ASSERT_TRUE(model.ok());
  auto rec = vgyro::ReadRecord(rec_, {});
  ASSERT_TRUE(rec.ok());
  const std::string holes = (dir_ / "holes.csv").string();
  {
    std::ifstream in(rec_);
    std::ofstream out(holes);
    std::string line;
    for (int k = -1; std::getline(in, line); ++k) {
      if (k == 100 || k == 200) {
        std::vector<std::string> cells;
        std::stringstream ss(line);
        for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
        if (k == 100) cells[3] = "nan";  // gyro g2
        if (k == 200) {
          for (size_t i = 1; i < cells.size(); ++i) cells[i] = i % 2 ? "NaN" : "";
        }
        line.clear();
        for (size_t i = 0; i < cells.size(); ++i) line += (i ? "," : "") + cells[i];
      }
      out << line << "\n";
    }
  }
  const std::string out = (dir_ / "f.csv").string();
  EXPECT_EQ(RunVgyro("fuse " + holes + " --model " + model_ + " -q -o " + out), 3);
  ASSERT_EQ(RunVgyro("fuse " + holes + " --model " + model_ + " --allow-missing --chunk 150 -q -o " + out), 0);
  std::ifstream f(out);
  std::vector<std::string> lines;
  for (std::string line; std::getline(f, line);) lines.push_back(line);
  ASSERT_EQ(lines.size(), 5001u);
  EXPECT_EQ(lines[201], std::to_string(static_cast<long long>(rec->time_s(200))) + ",nan,nan,0,0,none");
  vgyro::FuserOptions opt;
  opt.kind = vgyro::FuserKind::kOlc;
  auto fu = vgyro::MakeFuser(opt, *model);
  ASSERT_TRUE(fu.ok());
  Eigen::MatrixXd y = rec->samples;
  y(2, 100) = std::nan("");
  y.col(200).setConstant(std::nan(""));
  vgyro::FuseBatch lib;
  ASSERT_TRUE((*fu)->UpdateBatch(rec->time_s, y, &lib).ok());
  std::stringstream ss(lines[101]);
  FusedRow r;
  char c;
  ss >> r.t >> c >> r.rate >> c >> r.var >> c >> r.used >> c >> r.mask >> c;
  std::getline(ss, r.status);
  EXPECT_EQ(r.status, "subset");
  EXPECT_EQ(r.used, 5);
  EXPECT_EQ(r.mask, 63u & ~4u);
  EXPECT_NEAR(r.rate, lib.rate_rad_s(100), 1e-12 * (1 + std::abs(lib.rate_rad_s(100))));
  EXPECT_NEAR(r.var, lib.variance_rad2_per_s2(100), 1e-12 * lib.variance_rad2_per_s2(100));
  // Angle input has no missing-sample convention.
  EXPECT_EQ(RunVgyro("fuse " + holes + " --model " + model_ + " --allow-missing --input angle -q -o " + out), 3);
}

TEST_F(FuseCli, ExitCodes) {
  const std::string out = (dir_ / "o.csv").string();
  EXPECT_EQ(RunVgyro("fuse " + rec_ + " --model " + model_ + " --fuser nope -o " + out), 2);
  EXPECT_EQ(RunVgyro("fuse " + rec_ + " --model " + model_ + " -o " + out + " --columns g0,g1"), 3);
  EXPECT_EQ(RunVgyro("fuse " + (dir_ / "missing.csv").string() + " --model " + model_ + " -o " + out), 3);
  // A 100 Hz record against a 1 Hz model: the per-sample noise would be wrong.
  EXPECT_EQ(RunVgyro("fuse " + rec_ + " --sample-rate 100 --model " + model_ + " -o " + out), 3);
  // An indefinite Q with 1'Q^-1 1 < 0 (as the paper's Algorithm 2 can return): OLC and the KF cannot use it.
  const fs::path bad = dir_ / "indefinite.json";
  {
    std::ofstream f(bad);
    f << R"({"format": "vgyro-model", "version": 1, "sample_period_s": 1.0, "gyros": ["a", "b"],
            "R_rad2_per_s": [[1e-6, 0], [0, 1e-6]], "Q_rad2_per_s3": [[1e-12, -2e-12], [-2e-12, 1e-12]]})";
  }
  const fs::path rec2 = dir_ / "rec2.csv";
  {
    std::ofstream f(rec2);
    f << "t_s,a,b\n0,0.1,0.2\n1,0.1,0.2\n2,0.1,0.2\n";
  }
  EXPECT_EQ(RunVgyro("fuse " + rec2.string() + " --model " + bad.string() + " --fuser olc -o " + out), 4);
  EXPECT_EQ(RunVgyro("fuse " + rec2.string() + " --model " + bad.string() + " --fuser kalman -o " + out), 4);
  EXPECT_EQ(RunVgyro("fuse " + rec2.string() + " --model " + bad.string() + " --fuser average -o " + out), 0);
}

}  // namespace
