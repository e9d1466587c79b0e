// StatusOr::value() on an error is caught in every build type (issue 15 item 5): the process prints the
// status and aborts, instead of reading an empty optional (undefined behaviour in Release before).
#include <string>

#include <gtest/gtest.h>

#include "vgyro/core/status.h"

namespace vgyro {
namespace {

StatusOr<int> Fails() { return OutOfRangeError("need 16 samples, have 3"); }

TEST(StatusOrDeathTest, ValueOfAnErrorAbortsWithTheStatusInEveryBuild) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_DEATH({ (void)Fails().value(); },
               "StatusOr::value\\(\\) called on an error: kOutOfRange: need 16 samples, have 3");
  EXPECT_DEATH({ (void)*Fails(); }, "StatusOr::value\\(\\) called on an error");
  const StatusOr<std::string> s = NotFoundError("x.csv");
  EXPECT_DEATH({ (void)s->size(); }, "kNotFound: x.csv");
}

TEST(StatusOr, ValueOfASuccessIsTheValue) {
  StatusOr<int> v = 7;
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(v.value(), 7);
  EXPECT_EQ(*v, 7);
}

}  // namespace
}  // namespace vgyro
