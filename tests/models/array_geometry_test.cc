// The vgyro-array file and ArrayGeometry: every mounting form, validation, clear errors.
#include "vgyro/models/array_geometry.h"

#include <cmath>

#include <gtest/gtest.h>

#include "vgyro/models/array_geometry_io.h"

namespace vgyro {
namespace {

const char* kBoard = R"({"format": "vgyro-array", "version": 1,
  "imus": [
    {"name": "top", "columns": ["a_x", "a_y", "a_z"], "axes": ["x", "y", "z"]},
    {"name": "under", "columns": ["b_x", "b_y", "b_z"], "axes": ["-y", "-x", "-z"]},
    {"name": "rot", "columns": ["c_x", "c_y", "c_z"], "rotation": [[0, 1, 0], [-1, 0, 0], [0, 0, 1]]},
    {"name": "rpy", "columns": ["d_x", "d_y", "d_z"], "rpy_deg": [180, 0, 90]}],
  "gyros": [{"column": "skew", "axis": [0.6, 0.0, 0.8]}]})";

TEST(ArrayGeometry, ReadsEveryMountingForm) {
  auto g = ArrayGeometryFromJson(kBoard, "board.json");
  ASSERT_TRUE(g.ok()) << g.status().message();
  EXPECT_EQ(g->num_gyros(), 13);
  EXPECT_EQ(g->dimension(), 3);
  ASSERT_EQ(g->imus().size(), 4u);
  // Turned over: chip x measures -board y, chip y -board x, chip z -board z.
  Eigen::Matrix3d under;
  under << 0, -1, 0, -1, 0, 0, 0, 0, -1;
  EXPECT_LT((g->imus()[1].chip_from_body - under).norm(), 1e-15);
  EXPECT_EQ(g->H().row(g->IndexOf("b_y")), Eigen::RowVector3d(-1, 0, 0));
  // rpy (180, 0, 90): body_from_chip = Rz(90) Rx(180): chip x -> body y, chip y -> body x, chip z -> -z.
  Eigen::Matrix3d rpy;
  rpy << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  EXPECT_LT((g->imus()[3].chip_from_body - rpy).norm(), 1e-12);
  EXPECT_LT((g->H().row(12) - Eigen::RowVector3d(0.6, 0, 0.8)).norm(), 1e-15);
  // Round trip.
  auto g2 = ArrayGeometryFromJson(ArrayGeometryToJson(*g), "copy");
  ASSERT_TRUE(g2.ok()) << g2.status().message();
  EXPECT_LT((g2->H() - g->H()).norm(), 1e-15);
  EXPECT_EQ(g2->gyro_names(), g->gyro_names());
  // Columns accounted for.
  EXPECT_TRUE(CheckColumnsAccountedFor(*g, g->gyro_names(), "board.json").ok());
  std::vector<std::string> extra = g->gyro_names();
  extra.push_back("temp");
  Status s = CheckColumnsAccountedFor(*g, extra, "board.json");
  EXPECT_NE(s.message().find("'temp'"), std::string::npos) << s.message();
  extra.pop_back();
  extra.erase(extra.begin());
  s = CheckColumnsAccountedFor(*g, extra, "board.json");
  EXPECT_NE(s.message().find("'a_x'"), std::string::npos) << s.message();
}

TEST(ArrayGeometry, SingleAxisArrayHasRankOne) {
  auto g = ArrayGeometryFromJson(
      R"({"format": "vgyro-array", "version": 1, "single_axis": {"columns": ["g0", "g1", "g2"], "signs": [1, -1, 1]}})", "s");
  ASSERT_TRUE(g.ok()) << g.status().message();
  EXPECT_EQ(g->dimension(), 1);
  EXPECT_EQ(g->H()(1, 0), -1.0);
}

struct BadCase {
  const char* json;
  const char* expect;   // must appear in the message
};

TEST(ArrayGeometry, ErrorsNameTheFileAndTheKey) {
  const BadCase cases[] = {
      {R"({"format": "x", "version": 1})", "f.json: format"},
      {R"({"format": "vgyro-array", "version": 2})", "f.json: version"},
      {R"({"format": "vgyro-array", "version": 1, "imus": [{"columns": ["a", "b"], "axes": ["x", "y", "z"]}]})",
       "imus[0].columns"},
      {R"({"format": "vgyro-array", "version": 1, "imus": [{"columns": ["a", "b", "c"]}]})", "imus[0]: needs exactly one"},
      {R"({"format": "vgyro-array", "version": 1, "imus": [{"columns": ["a", "b", "c"], "axes": ["x", "x", "z"]}]})",
       "imus[0].axes"},
      {R"({"format": "vgyro-array", "version": 1, "imus": [{"columns": ["a", "b", "c"], "axes": ["-x", "y", "z"]}]})",
       "reflection"},
      {R"({"format": "vgyro-array", "version": 1, "imus": [{"columns": ["a", "b", "c"], "rotation": [[1, 0, 0], [0, 1, 0], [0, 0.5, 1]]}]})",
       "imus[0].rotation: not orthonormal"},
      {R"({"format": "vgyro-array", "version": 1, "gyros": [{"column": "a", "axis": [1, 1, 0]}]})", "gyros[0].axis: norm"},
      {R"({"format": "vgyro-array", "version": 1, "gyros": [{"column": "a", "axis": [1, 0, 0]}, {"column": "b", "axis": [0, 1, 0]}, {"column": "c", "axis": [-1, 0, 0]}]})",
       "rank 2"},
      {R"({"format": "vgyro-array", "version": 1, "gyros": [{"column": "a", "axis": [1, 0, 0]}, {"column": "a", "axis": [0, 1, 0]}, {"column": "c", "axis": [0, 0, 1]}]})",
       "appears twice"},
      {R"({"format": "vgyro-array", "version": 1, "imu": []})", "f.json: imu: unknown key"},
      {R"({"format": "vgyro-array", "version": 1, "single_axis": {"columns": ["a"], "signs": [2]}})", "single_axis.signs"},
      {R"({"format": "vgyro-array", "version": 1,)", "f.json: not valid JSON"},
  };
  for (const BadCase& c : cases) {
    auto g = ArrayGeometryFromJson(c.json, "f.json");
    ASSERT_FALSE(g.ok()) << c.json;
    EXPECT_NE(g.status().message().find(c.expect), std::string::npos) << g.status().message();
  }
  EXPECT_EQ(LoadArrayGeometry("/nonexistent/array.json").status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace vgyro
