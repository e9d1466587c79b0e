// `vgyro fuse` / `vgyro compare` against a model (tools/column_match.h): columns matched by name (any order,
// extra columns), a missing gyro named with the options, --match position, and the white-noise unit check.
#include <string>

#include <gtest/gtest.h>

#include "tool_test_util.h"
#include "vgyro/core/record_io.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::RunVgyro;

struct Files {
  std::string dir, model, ordered, shuffled, missing, degs, unnamed;
};

Files Make(const std::string& name) {
  Files f;
  f.dir = testing::TempDir(name);
  Eigen::Matrix3d r, q;
  r << 1.0, 0.2, 0.0, 0.2, 2.0, 0.1, 0.0, 0.1, 1.5;
  q = Eigen::Vector3d(1.0, 2.0, 3.0).asDiagonal();
  auto model = ArrayNoiseModel::Create(0.01, r * 1e-8, q * 1e-8, {"a", "b", "c"});
  EXPECT_TRUE(model.ok());
  f.model = f.dir + "/m.json";
  EXPECT_TRUE(SaveModel(*model, f.model).ok());
  SimulatorOptions so;
  so.profile.kind = RateProfile::Kind::kSinusoid;  // motion: the check must not mistake it for noise
  so.profile.amplitude_rad_s = 1.0;
  so.profile.frequency_hz = 0.5;
  auto sim = ArraySimulator::Create(*model, so);
  GyroRecord rec;
  rec.samples.resize(3, 5000);
  sim->Generate(rec.samples);
  rec.sample_period_s = 0.01;
  rec.gyro_names = {"a", "b", "c"};
  f.ordered = f.dir + "/ordered.csv";
  EXPECT_TRUE(WriteRecord(rec, f.ordered, {}).ok());
  GyroRecord sh = rec;
  sh.gyro_names = {"x", "c", "b", "a"};
  sh.samples.resize(4, rec.num_epochs());
  sh.samples.row(0).setConstant(7.0);
  sh.samples.row(1) = rec.samples.row(2);
  sh.samples.row(2) = rec.samples.row(1);
  sh.samples.row(3) = rec.samples.row(0);
  f.shuffled = f.dir + "/shuffled.csv";
  EXPECT_TRUE(WriteRecord(sh, f.shuffled, {}).ok());
  GyroRecord mi = rec;
  mi.gyro_names = {"a", "b", "z"};
  f.missing = f.dir + "/missing.csv";
  EXPECT_TRUE(WriteRecord(mi, f.missing, {}).ok());
  GyroRecord dg = rec;
  dg.samples *= 57.29577951308232;
  f.degs = f.dir + "/degs.csv";
  EXPECT_TRUE(WriteRecord(dg, f.degs, {}).ok());
  GyroRecord un = rec;
  un.gyro_names = {"g0", "g1", "g2"};
  f.unnamed = f.dir + "/unnamed.csv";
  EXPECT_TRUE(WriteRecord(un, f.unnamed, {}).ok());
  return f;
}

TEST(ColumnMatch, FuseMatchesByNameInAnyOrder) {
  const Files f = Make("fuse");
  auto r = RunVgyro("fuse " + f.ordered + " --model " + f.model + " -q -o " + f.dir + "/o1.csv", f.dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunVgyro("fuse " + f.shuffled + " --model " + f.model + " -q -o " + f.dir + "/o2.csv", f.dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(testing::ReadFile(f.dir + "/o1.csv"), testing::ReadFile(f.dir + "/o2.csv"));
  // A reversed --columns list is reordered to the model's order, not used by position.
  r = RunVgyro("fuse " + f.ordered + " --model " + f.model + " --columns c,b,a -q -o " + f.dir + "/o3.csv", f.dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(testing::ReadFile(f.dir + "/o1.csv"), testing::ReadFile(f.dir + "/o3.csv"));
  // Missing gyro: named, with the options.
  r = RunVgyro("fuse " + f.missing + " --model " + f.model + " -q -o " + f.dir + "/o4.csv", f.dir);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("no column c of the model's gyros"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--match position"), std::string::npos) << r.err;
  // By position on request.
  r = RunVgyro("fuse " + f.unnamed + " --model " + f.model + " --match position -q -o " + f.dir + "/o5.csv", f.dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(testing::ReadFile(f.dir + "/o1.csv"), testing::ReadFile(f.dir + "/o5.csv"));
}

TEST(ColumnMatch, NoiseLevelCheckNamesTheUnitMistake) {
  const Files f = Make("noise");
  // deg/s read as rad/s: 57.3x the model's white noise.
  auto r = RunVgyro("fuse " + f.degs + " --model " + f.model + " -q -o " + f.dir + "/o.csv", f.dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("--rate-unit deg/s"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("57.3x"), std::string::npos) << r.err;
  r = RunVgyro("fuse " + f.degs + " --model " + f.model + " --rate-unit deg/s -q -o " + f.dir + "/o.csv", f.dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  r = RunVgyro("compare " + f.degs + " --model " + f.model + " -q --json " + f.dir + "/c.json", f.dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("--rate-unit deg/s"), std::string::npos) << r.err;
  r = RunVgyro("fuse " + f.degs + " --model " + f.model + " --skip-noise-check -q -o " + f.dir + "/o.csv", f.dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

}  // namespace
}  // namespace vgyro
