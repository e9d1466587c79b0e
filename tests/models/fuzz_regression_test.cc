// Regression tests for inputs found by the model JSON fuzz target (tests/fuzz/fuzz_model_json.cc).
// Each test is one crash (or broken property) the fuzzer found, reduced by hand.
#include <string>

#include <gtest/gtest.h>

#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

// Found 2026-12-14: a number too large for a double ("3.48e54375") made nlohmann::json throw
// out_of_range (406, "number overflow") through ModelFromJson, which only caught parse_error: the
// process aborted. Now it is a kInvalidArgument naming the source.
TEST(ModelFuzzRegression, NumberOverflowIsAnErrorNotAnException) {
  const std::string text =
      R"({"format": "vgyro-model", "version": 1, "sample_period_s": 1.0, "gyros": ["a"],)"
      R"( "R_rad2_per_s": [[3.4893689986282585e54375]], "Q_rad2_per_s3": [[1e-12]]})";
  auto m = ModelFromJson(text, "overflow.json");
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(m.status().message().find("overflow.json"), std::string::npos) << m.status().ToString();
  EXPECT_NE(m.status().message().find("overflow"), std::string::npos) << m.status().ToString();
}

// The same in a key that is not read (the whole document is parsed first).
TEST(ModelFuzzRegression, NumberOverflowAnywhereIsAnError) {
  auto m = ModelFromJson(R"({"format": "vgyro-model", "x": -1e400})", "any.json");
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vgyro
