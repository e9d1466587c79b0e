// Allan estimators against published / independent reference values (tests/data/*/README.md).
#include <cmath>
#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/allan/allan.h"
#include "vgyro/core/record_io.h"

namespace vgyro {
namespace {

using ::vgyro::testing::SharedPath;

GyroRecord Read(const std::string& rel, double rate_hz, InputKind kind) {
  ReadOptions opt;
  opt.sample_rate_hz = rate_hz;
  opt.input = kind;
  StatusOr<GyroRecord> rec = ReadRecord(SharedPath(rel), opt);
  EXPECT_TRUE(rec.ok()) << rec.status().ToString();
  return rec.ok() ? *rec : GyroRecord();
}

// NIST SP 1065 NBS14 1000-point set: ADEV and OADEV at tau = 1, 10, 100 (7 significant digits).
TEST(AllanReference, Nbs14AdevAndOadev) {
  const GyroRecord rec = Read("data/nbs14/nbs14_1000.csv", 1.0, InputKind::kRate);
  ASSERT_EQ(rec.num_epochs(), 1000);
  const std::vector<std::int64_t> m = {1, 10, 100};
  const double adev[] = {2.922319e-01, 9.965736e-02, 3.897804e-02};
  const double oadev[] = {2.922319e-01, 9.159953e-02, 3.241343e-02};
  auto no = ComputeAllanCovariance(rec, AllanEstimator::kNonOverlapping, m);
  auto ov = ComputeAllanCovariance(rec, AllanEstimator::kOverlapping, m);
  ASSERT_TRUE(no.ok() && ov.ok());
  for (size_t k = 0; k < 3; ++k) {
    // Published to 7 digits: half a unit in the 7th digit is <= 1.7e-6 relative; the README asks 1e-6.
    EXPECT_NEAR(std::sqrt(no->ac[k](0, 0)), adev[k], 1e-6 * adev[k]) << "m = " << m[k];
    EXPECT_NEAR(std::sqrt(ov->ac[k](0, 0)), oadev[k], 1e-6 * oadev[k]) << "m = " << m[k];
  }
}

struct Stable32Row {
  std::int64_t m, count;
  double sigma;
};
std::vector<Stable32Row> ReadStable32(const std::string& rel) {
  std::ifstream in(SharedPath(rel));
  EXPECT_TRUE(in.good()) << rel;
  std::vector<Stable32Row> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    Stable32Row r;
    double tau, alpha, lo, hi;
    if (ss >> r.m >> tau >> r.count >> alpha >> lo >> r.sigma >> hi) rows.push_back(r);
  }
  return rows;
}

void CheckStable32(const GyroRecord& rec, AllanEstimator est, const std::string& table) {
  const std::vector<Stable32Row> rows = ReadStable32(table);
  ASSERT_FALSE(rows.empty()) << table;
  std::vector<std::int64_t> m;
  for (const auto& r : rows) m.push_back(r.m);
  auto set = ComputeAllanCovariance(rec, est, m);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_EQ(set->m.size(), rows.size());
  double worst = 0.0;
  for (size_t k = 0; k < rows.size(); ++k) {
    EXPECT_EQ(set->m[k], rows[k].m);
    EXPECT_EQ(set->count[k], rows[k].count) << table << " m = " << rows[k].m;
    const double sigma = std::sqrt(set->ac[k](0, 0));
    // The tables print 5 significant digits (x.xxxxe-yy): rounding alone is up to 1e-4 relative.
    EXPECT_NEAR(sigma, rows[k].sigma, 1e-4 * rows[k].sigma) << table << " m = " << rows[k].m;
    worst = std::max(worst, std::abs(sigma / rows[k].sigma - 1.0));
  }
  std::cout << table << ": " << rows.size() << " rows, worst relative difference " << worst << "\n";
}

// Stable32 1.60 tables for PHASE.DAT (phase = angle input, tau0 = 1 s).
TEST(AllanReference, Stable32PhaseDatAllTables) {
  const GyroRecord rec = Read("data/stable32_phasedat/PHASE.DAT", 1.0, InputKind::kAngle);
  ASSERT_EQ(rec.num_epochs(), 1001);
  CheckStable32(rec, AllanEstimator::kNonOverlapping, "data/stable32_phasedat/phase_dat_adev.txt");
  CheckStable32(rec, AllanEstimator::kNonOverlapping, "data/stable32_phasedat/phase_dat_adev_octave.txt");
  CheckStable32(rec, AllanEstimator::kOverlapping, "data/stable32_phasedat/phase_dat_oadev.txt");
  CheckStable32(rec, AllanEstimator::kOverlapping, "data/stable32_phasedat/phase_dat_oadev_octave.txt");
}

// SigmaTheta GCoDev on three phase series: signed overlapping Allan covariance, 3 pairs x 16 octaves.
TEST(AllanReference, SigmaThetaGcodevSignedCovariance) {
  const GyroRecord rec = Read("data/sigmatheta_gcodev/gcodev_phases_seed42.csv.gz", 1.0, InputKind::kAngle);
  ASSERT_EQ(rec.num_gyros(), 3);
  ASSERT_EQ(rec.num_epochs(), 100000);
  std::vector<std::int64_t> m;
  for (int j = 0; j <= 15; ++j) m.push_back(std::int64_t{1} << j);
  auto set = ComputeAllanCovariance(rec, AllanEstimator::kOverlapping, m);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  auto index = [&](const std::string& name) {
    for (int i = 0; i < 3; ++i) {
      if (set->gyro_names[static_cast<size_t>(i)] == "phase" + name) return i;
    }
    ADD_FAILURE() << "no column phase" << name;
    return 0;
  };
  int values = 0;
  double worst = 0.0;
  for (const auto& pair : std::vector<std::pair<std::string, std::string>>{{"BC", "AB"}, {"BC", "CA"}, {"CA", "AB"}}) {
    const std::string file = SharedPath("data/sigmatheta_gcodev/gcodev_" + pair.first + "_" + pair.second + ".txt");
    std::ifstream in(file);
    ASSERT_TRUE(in.good()) << file;
    const int a = index(pair.first), b = index(pair.second);
    std::string line;
    size_t k = 0;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream ss(line);
      double af, gcodev;
      ASSERT_TRUE(static_cast<bool>(ss >> af >> gcodev)) << file << ": " << line;
      ASSERT_LT(k, m.size());
      ASSERT_EQ(static_cast<std::int64_t>(af), m[k]);
      const double want = std::copysign(gcodev * gcodev, gcodev);  // signed Allan covariance (README)
      const double got = set->ac[k](a, b);
      EXPECT_NEAR(got, want, 1e-9 * std::abs(want)) << file << " m = " << m[k];
      EXPECT_EQ(set->count[k], 100000 - 2 * m[k]);  // n = N - 2m terms (N phase points)
      worst = std::max(worst, std::abs(got / want - 1.0));
      ++k;
      ++values;
    }
    EXPECT_EQ(k, m.size()) << file;
  }
  EXPECT_EQ(values, 48);
  std::cout << "GCoDev: " << values << " values, worst relative difference " << worst << "\n";
}

// synimu (independent R implementation): all 13 non-overlapping 6 x 6 Allan covariance matrices.
TEST(AllanReference, SynimuVz6AllanCovarianceMatrices) {
  const GyroRecord rec = Read("data/synimu_vz6/vz6_input.csv.gz", 1.0, InputKind::kRate);
  ASSERT_EQ(rec.num_gyros(), 6);
  ASSERT_EQ(rec.num_epochs(), 65536);
  std::ifstream in(SharedPath("data/synimu_vz6/vz6_synimu.txt"));
  ASSERT_TRUE(in.good());
  std::vector<std::int64_t> m;
  std::vector<Eigen::MatrixXd> want;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ss(line);
    std::string key;
    ss >> key;
    if (key == "scales") {
      std::int64_t v;
      while (ss >> v) m.push_back(v);
    } else if (key == "acov_m") {
      std::int64_t mm;
      ss >> mm;
      Eigen::MatrixXd a(6, 6);
      for (int c = 0; c < 6; ++c) {
        for (int r = 0; r < 6; ++r) ASSERT_TRUE(static_cast<bool>(ss >> a(r, c))) << "acov_m " << mm;
      }
      ASSERT_EQ(mm, m[want.size()]);
      want.push_back(a);
    }
  }
  ASSERT_EQ(m.size(), 13u);
  ASSERT_EQ(want.size(), m.size());
  // The default octave set is the paper's, and equals synimu's.
  auto paper = MakeScales("octave", 65536, AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(paper.ok());
  EXPECT_EQ(*paper, m);
  auto set = ComputeAllanCovariance(rec, AllanEstimator::kNonOverlapping, m);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  double worst = 0.0;
  for (size_t k = 0; k < m.size(); ++k) {
    for (int i = 0; i < 6; ++i) {
      for (int j = 0; j < 6; ++j) {
        const double w = want[k](i, j);
        EXPECT_NEAR(set->ac[k](i, j), w, 1e-12 * std::abs(w)) << "m = " << m[k] << " (" << i << "," << j << ")";
        worst = std::max(worst, std::abs(set->ac[k](i, j) / w - 1.0));
      }
    }
  }
  std::cout << "synimu: 13 x 36 values, worst relative difference " << worst << "\n";
}

}  // namespace
}  // namespace vgyro
