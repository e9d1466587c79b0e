// `vgyro allan` end to end: CSV layout of INTERFACES.md, values equal to the library's, exit codes.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/calib/allan.h"
#include "vgyro/core/record_io.h"

namespace {

namespace fs = std::filesystem;
using ::vgyro::testing::SharedPath;

int RunVgyro(const std::string& args) {
  const std::string cmd = std::string(VGYRO_EXE) + " " + args + " 2>/dev/null";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

struct Csv {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  int Col(const std::string& name) const {
    for (size_t i = 0; i < header.size(); ++i) {
      if (header[i] == name) return static_cast<int>(i);
    }
    ADD_FAILURE() << "no column " << name;
    return 0;
  }
};

Csv ReadCsv(const fs::path& p) {
  Csv csv;
  std::ifstream f(p);
  std::string line;
  bool first = true;
  while (std::getline(f, line)) {
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> row;
    while (std::getline(ss, cell, ',')) {
      if (first) {
        csv.header.push_back(cell);
      } else {
        row.push_back(std::stod(cell));
      }
    }
    if (!first) csv.rows.push_back(row);
    first = false;
  }
  return csv;
}

class AllanCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(VGYRO_TEST_TMP) /
           ("vgyro_allan_cli_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(AllanCli, CovarianceTableMatchesLibraryBothEstimators) {
  const std::string in = SharedPath("data/synimu_vz6/vz6_input.csv.gz");
  vgyro::ReadOptions ro;
  ro.sample_rate_hz = 1.0;
  auto rec = vgyro::ReadRecord(in, ro);
  ASSERT_TRUE(rec.ok());
  for (const std::string est : {"nonoverlapping", "overlapping"}) {
    const fs::path out = dir_ / (est + ".csv");
    ASSERT_EQ(RunVgyro("allan " + in + " --sample-rate 1 --covariance --precision 17 --estimator " + est + " -o " +
                       out.string()),
              0);
    const Csv csv = ReadCsv(out);
    ASSERT_GE(csv.header.size(), 3u + 18u + 15u);
    EXPECT_EQ(csv.header[0], "m");
    EXPECT_EQ(csv.header[1], "tau_s");
    EXPECT_EQ(csv.header[2], "count");
    EXPECT_EQ(csv.header[3], "adev_g0");
    EXPECT_EQ(csv.header[4], "adev_lo_g0");
    EXPECT_EQ(csv.header[5], "adev_hi_g0");
    const auto e = *vgyro::ParseAllanEstimator(est);
    auto m = vgyro::MakeScales("octave", 65536, e);
    ASSERT_TRUE(m.ok());
    auto set = vgyro::ComputeAllanCovariance(*rec, e, *m);
    ASSERT_TRUE(set.ok());
    ASSERT_EQ(csv.rows.size(), m->size());
    for (size_t k = 0; k < m->size(); ++k) {
      const auto& row = csv.rows[k];
      EXPECT_EQ(row[0], static_cast<double>((*m)[k]));
      EXPECT_EQ(row[2], static_cast<double>(set->count[k]));
      for (int i = 0; i < 6; ++i) {
        const std::string g = "g" + std::to_string(i);
        EXPECT_NEAR(row[static_cast<size_t>(csv.Col("adev_" + g))], std::sqrt(set->ac[k](i, i)),
                    1e-14 * std::sqrt(set->ac[k](i, i)));
        EXPECT_LT(row[static_cast<size_t>(csv.Col("adev_lo_" + g))], row[static_cast<size_t>(csv.Col("adev_" + g))]);
        EXPECT_GT(row[static_cast<size_t>(csv.Col("adev_hi_" + g))], row[static_cast<size_t>(csv.Col("adev_" + g))]);
      }
      EXPECT_NEAR(row[static_cast<size_t>(csv.Col("acov_g2_g3"))], set->ac[k](2, 3), 1e-14 * std::abs(set->ac[k](2, 3)));
    }
  }
}

TEST_F(AllanCli, AngleInputRateUnitAndExplicitScales) {
  const fs::path out = dir_ / "phase.csv";
  ASSERT_EQ(RunVgyro("allan " + SharedPath("data/stable32_phasedat/PHASE.DAT") +
                     " --sample-rate 1 --input angle --estimator nonoverlapping --taus 1,10,100 --rate-unit deg/s -o " +
                     out.string()),
            0);
  const Csv csv = ReadCsv(out);
  ASSERT_EQ(csv.rows.size(), 3u);
  EXPECT_EQ(csv.rows[1][0], 10.0);
  EXPECT_EQ(csv.rows[1][2], 99.0);                            // Stable32 term count
  EXPECT_NEAR(csv.rows[1][3], 9.9657e-02, 1e-4 * 9.9657e-02);  // Stable32 sigma, in the input unit
}

TEST_F(AllanCli, ExitCodes) {
  const fs::path out = dir_ / "x.csv";
  // Missing file: bad input (3).
  EXPECT_EQ(RunVgyro("allan " + (dir_ / "missing.csv").string() + " --sample-rate 1 -o " + out.string()), 3);
  // Malformed scale spec: usage (2).
  EXPECT_EQ(RunVgyro("allan " + SharedPath("data/nbs14/nbs14_1000.csv") + " --sample-rate 1 --taus foo -o " +
                     out.string()),
            2);
  // Too short for the requested scale: the data cannot support it (4).
  EXPECT_EQ(RunVgyro("allan " + SharedPath("data/nbs14/nbs14_1000.csv") + " --sample-rate 1 --taus 600 -o " +
                     out.string()),
            4);
  // Non-numeric cell: bad input (3), message names FILE:LINE.
  const fs::path bad = dir_ / "bad.csv";
  {
    std::ofstream f(bad);
    f << "g0,g1\n1,2\n3,nan\n5,6\n";
  }
  EXPECT_EQ(RunVgyro("allan " + bad.string() + " --sample-rate 1 --estimator nonoverlapping -o " + out.string()), 3);
  const std::string cmd = std::string(VGYRO_EXE) + " allan " + bad.string() + " --sample-rate 1 -o " + out.string() +
                          " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  char buf[4096];
  std::string msg;
  while (fgets(buf, sizeof buf, p) != nullptr) msg += buf;
  pclose(p);
  EXPECT_NE(msg.find("bad.csv:3"), std::string::npos) << msg;
  // No arguments: usage.
  EXPECT_EQ(RunVgyro("allan"), 2);
}

}  // namespace
