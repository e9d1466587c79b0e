// tools/segments.h PrepareRecord: a --map (gyro i = sign_i * column source_i, sources repeated or not, some
// columns left out) and --accel-columns give, bit for bit, the gyro rows and accelerometer rows a plain
// reference computes by indexing the record as read (the map now runs in the record's own storage, and the
// gyro rows are compacted in place instead of copied); and `vgyro calibrate` with --map and --accel-columns
// writes the same model file as on a record that holds the mapped gyros only.
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "segments.h"
#include "tool_test_util.h"
#include "vgyro/core/record_io.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro::tools {
namespace {

// Columns c0..c{rows-1}: noise with a NaN, a -0.0 and an infinity in them (copied bit for bit).
GyroRecord Record(int rows, Eigen::Index n) {
  GyroRecord rec;
  rec.sample_period_s = 0.01;
  rec.samples.resize(rows, n);
  std::mt19937_64 gen(11);
  std::normal_distribution<double> d(0.0, 1.0);
  for (Eigen::Index k = 0; k < n; ++k) {
    for (int i = 0; i < rows; ++i) rec.samples(i, k) = d(gen);
  }
  if (n > 9) {
    rec.samples(1, 7) = std::numeric_limits<double>::quiet_NaN();
    rec.samples(2, 9) = -0.0;
  }
  rec.samples(rows - 1, n - 1) = std::numeric_limits<double>::infinity();
  for (int i = 0; i < rows; ++i) rec.gyro_names.push_back("c" + std::to_string(i));
  return rec;
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

struct Entry {
  std::string name;
  int source;
  double sign;
};

// PrepareRecord on `rec` against the reference: gyro i, epoch k is sign_i * rec(source_i, k); accelerometer
// row j is rec(accel_j, k) / rate_unit_factor.
void ExpectAsReference(const GyroRecord& rec, const std::vector<Entry>& map, const std::vector<int>& accel) {
  const double factor = 0.0174532925199432957;  // deg/s
  RealRecordArgs args;
  for (const auto& e : map) {
    args.map.push_back(e.name + "=" + (e.sign < 0 ? "-" : "") + rec.gyro_names[static_cast<size_t>(e.source)]);
  }
  for (int a : accel) args.accel_columns.push_back(rec.gyro_names[static_cast<size_t>(a)]);
  auto p = PrepareRecord(rec, args, factor);
  ASSERT_TRUE(p.ok()) << p.status().message();
  std::vector<Entry> expect = map;
  if (map.empty()) {
    for (int i = 0; i < rec.samples.rows(); ++i) {
      bool is_accel = false;
      for (int a : accel) is_accel = is_accel || a == i;
      if (!is_accel) expect.push_back({rec.gyro_names[static_cast<size_t>(i)], i, 1.0});
    }
  }
  const Eigen::Index n = rec.num_epochs();
  ASSERT_EQ(p->gyro.samples.rows(), static_cast<Eigen::Index>(expect.size()));
  ASSERT_EQ(p->gyro.samples.cols(), n);
  ASSERT_EQ(p->gyro.gyro_names.size(), expect.size());
  int wrong = 0;
  for (size_t i = 0; i < expect.size(); ++i) {
    EXPECT_EQ(p->gyro.gyro_names[i], expect[i].name);
    for (Eigen::Index k = 0; k < n; ++k) {
      const double want = expect[i].sign * rec.samples(expect[i].source, k);
      if (!SameBits(p->gyro.samples(static_cast<Eigen::Index>(i), k), want) && ++wrong <= 5) {
        ADD_FAILURE() << "gyro " << i << " epoch " << k << ": " << p->gyro.samples(static_cast<Eigen::Index>(i), k)
                      << " != " << want;
      }
    }
  }
  ASSERT_EQ(p->accel.rows(), static_cast<Eigen::Index>(accel.size()));
  for (size_t j = 0; j < accel.size(); ++j) {
    EXPECT_EQ(p->accel_names[j], rec.gyro_names[static_cast<size_t>(accel[j])]);
    for (Eigen::Index k = 0; k < n; ++k) {
      const double want = rec.samples(accel[j], k) / factor;
      if (!SameBits(p->accel(static_cast<Eigen::Index>(j), k), want) && ++wrong <= 5) {
        ADD_FAILURE() << "accel " << j << " epoch " << k;
      }
    }
  }
  EXPECT_EQ(wrong, 0);
}

TEST(PrepareRecord, GeneralMapWithAccelerometersIsTheReference) {
  const GyroRecord rec = Record(7, 1001);
  // Fewer gyros than columns (compacted in place, the tail released): a column twice, one also an accelerometer
  // channel, one column unused.
  ExpectAsReference(rec, {{"a", 3, 1.0}, {"b", 0, -1.0}, {"c", 6, 1.0}, {"d", 3, -1.0}}, {1, 4});
  ExpectAsReference(rec, {{"a", 5, -1.0}, {"b", 2, 1.0}}, {6, 0, 3});
  // As many gyros as columns, not a permutation (in place, nothing released).
  ExpectAsReference(rec, {{"a", 1, 1.0}, {"b", 1, -1.0}, {"c", 0, 1.0}, {"d", 2, 1.0}, {"e", 4, -1.0}, {"f", 5, 1.0},
                          {"g", 5, -1.0}},
                    {6});
  // A signed permutation of every column.
  ExpectAsReference(rec, {{"a", 6, 1.0}, {"b", 5, -1.0}, {"c", 4, 1.0}, {"d", 3, 1.0}, {"e", 2, -1.0}, {"f", 1, 1.0},
                          {"g", 0, 1.0}},
                    {});
  // More gyros than columns (a copy).
  ExpectAsReference(rec, {{"a", 0, 1.0}, {"b", 0, -1.0}, {"c", 1, 1.0}, {"d", 2, 1.0}, {"e", 3, 1.0}, {"f", 4, 1.0},
                          {"g", 5, 1.0}, {"h", 6, -1.0}},
                    {});
}

TEST(PrepareRecord, AccelerometerColumnsLeaveTheGyrosInOrder) {
  const GyroRecord rec = Record(6, 999);
  ExpectAsReference(rec, {}, {4, 5});
  ExpectAsReference(rec, {}, {0, 3});
  ExpectAsReference(rec, {}, {2});
  ExpectAsReference(rec, {}, {});
  const GyroRecord one = Record(3, 1);  // a single epoch
  ExpectAsReference(one, {}, {1});
  ExpectAsReference(one, {{"a", 2, -1.0}}, {0});
}

TEST(PrepareRecord, CalibrateWithMapAndAccelerometersWritesTheModelOfTheMappedRecord) {
  const std::string dir = testing::TempDir("map");
  Eigen::MatrixXd rd(3, 3), qd(3, 3);
  rd << 1.0, 0.2, 0.0, 0.2, 2.0, 0.1, 0.0, 0.1, 1.5;
  qd = Eigen::Vector3d(1.0, 1.5, 2.0).asDiagonal();
  const double T = 0.01;
  auto model = ArrayNoiseModel::Create(T, 1e-6 * rd * T, 3e-10 * qd / T, {"a", "b", "c"});
  ASSERT_TRUE(model.ok());
  SimulatorOptions so;
  so.seed = 8;
  auto sim = ArraySimulator::Create(*model, so);
  ASSERT_TRUE(sim.ok());
  GyroRecord ref;
  ref.samples.resize(3, 40000);
  sim->Generate(ref.samples);
  ref.sample_period_s = T;
  ref.gyro_names = {"a", "b", "c"};
  ASSERT_TRUE(WriteRecord(ref, dir + "/ref.csv", {}).ok());
  // The same gyros as board columns (b upside down), between two accelerometer channels and an unused column.
  GyroRecord raw;
  raw.sample_period_s = T;
  raw.gyro_names = {"acc_x", "chip_c", "unused", "chip_b", "acc_z", "chip_a"};
  raw.samples.resize(6, ref.num_epochs());
  std::mt19937_64 gen(3);
  std::normal_distribution<double> d(0.0, 1.0);
  for (Eigen::Index k = 0; k < raw.num_epochs(); ++k) {
    raw.samples(0, k) = 9.81 + 0.01 * d(gen);
    raw.samples(2, k) = d(gen);
    raw.samples(4, k) = 0.01 * d(gen);
  }
  raw.samples.row(1) = ref.samples.row(2);
  raw.samples.row(3) = -ref.samples.row(1);
  raw.samples.row(5) = ref.samples.row(0);
  ASSERT_TRUE(WriteRecord(raw, dir + "/raw.csv", {}).ok());
  auto r = testing::RunVgyro("calibrate -q --allow-unidentified --allow-misfit " + dir + "/ref.csv -o " + dir +
                                 "/ref.json",
                             dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = testing::RunVgyro("calibrate -q --allow-unidentified --allow-misfit " + dir +
                            "/raw.csv --map a=chip_a,b=-chip_b,c=chip_c --accel-columns acc_x,acc_z -o " + dir +
                            "/map.json",
                        dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(testing::ReadFile(dir + "/map.json"), testing::ReadFile(dir + "/ref.json"));
  // --accel-columns alone: every other column a gyro, in the record's order.
  GyroRecord plain = raw;
  plain.samples.row(3) = ref.samples.row(1);
  plain.gyro_names = {"acc_x", "c", "u", "b", "acc_z", "a"};
  ASSERT_TRUE(WriteRecord(plain, dir + "/plain.csv", {}).ok());
  GyroRecord gyros;
  gyros.sample_period_s = T;
  gyros.gyro_names = {"c", "u", "b", "a"};
  gyros.samples.resize(4, raw.num_epochs());
  const int gyro_rows[] = {1, 2, 3, 5};
  for (int i = 0; i < 4; ++i) gyros.samples.row(i) = plain.samples.row(gyro_rows[i]);
  ASSERT_TRUE(WriteRecord(gyros, dir + "/gyros.csv", {}).ok());
  r = testing::RunVgyro("calibrate -q --allow-unidentified --allow-misfit " + dir + "/gyros.csv -o " + dir +
                            "/gyros.json",
                        dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = testing::RunVgyro("calibrate -q --allow-unidentified --allow-misfit " + dir +
                            "/plain.csv --accel-columns acc_x,acc_z -o " + dir + "/plain.json",
                        dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(testing::ReadFile(dir + "/plain.json"), testing::ReadFile(dir + "/gyros.json"));
}

}  // namespace
}  // namespace vgyro::tools
