// report.md lists every note once (it used to repeat each in the summary block, the fit section and the notes).
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tool_test_util.h"
#include "vgyro/core/record_io.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

int Count(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST(ReportNotes, CalibrationReportListsEachNoteOnce) {
  const std::string dir = testing::TempDir("notes");
  // White noise only: the random walk is not identified, which produces per-gyro notes.
  auto model = ArrayNoiseModel::Create(0.01, Eigen::Matrix2d::Identity() * 1e-8, Eigen::Matrix2d::Zero(), {"a", "b"});
  ASSERT_TRUE(model.ok());
  auto sim = ArraySimulator::Create(*model, {});
  ASSERT_TRUE(sim.ok());
  GyroRecord rec;
  rec.samples.resize(2, 20000);
  sim->Generate(rec.samples);
  rec.sample_period_s = 0.01;
  rec.gyro_names = {"a", "b"};
  ASSERT_TRUE(WriteRecord(rec, dir + "/r.csv", {}).ok());
  auto r = testing::RunVgyro("calibrate " + dir + "/r.csv --allow-unidentified -o " + dir + "/m.json --report " +
                                 dir + "/rep",
                             dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string md = testing::ReadFile(dir + "/rep/report.md");
  // The notes as the summary prints them ("note: ..." on stderr).
  std::vector<std::string> notes;
  for (size_t at = r.err.find("note: "); at != std::string::npos; at = r.err.find("note: ", at + 1)) {
    notes.push_back(r.err.substr(at + 6, r.err.find('\n', at) - at - 6));
  }
  ASSERT_GE(notes.size(), 2u) << r.err;
  for (const auto& n : notes) EXPECT_EQ(Count(md, n), 1) << n << "\n" << md;
}

}  // namespace
}  // namespace vgyro
