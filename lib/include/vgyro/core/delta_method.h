// vgyro/core/delta_method.h: the first-order (delta-method) standard error of a square root, the one home
// of the formula (issue 15 item 3).
//
// For y = f sqrt(x), x >= 0 estimated with standard error se_x, the delta method gives
//   se_y = f se_x / (2 sqrt(x))      (computed in this form: fewest roundings)
// (e.g. ARW from the white-noise PSD R with f = kRadToDeg * 60, RRW from Q with f = kRadToDeg * 3600^1.5).
// At x <= 0 the derivative of sqrt is infinite and the first-order SE does not exist. The rule there is
// the caller's choice, stated at each call:
//   kNaN    not a number: "no standard error" (the report and validate tables, JSON null). The default.
//   kZero   0 (CalibrationResult's per-gyro ARW/RRW standard errors, which flag an unidentified term
//           separately, with its upper bound).
//   kBound  f sqrt(max(se_x, 0)): at x = 0 the one-sigma upper end of y (x <= se_x gives y <= f sqrt(se_x));
//           the extra noise terms of the joint fit.
#ifndef VGYRO_CORE_DELTA_METHOD_H_
#define VGYRO_CORE_DELTA_METHOD_H_

namespace vgyro {

enum class SqrtStderrAtZero { kNaN, kZero, kBound };

// se of f sqrt(x) given se_x (x > 0), else the rule at_zero. No check of se_x (a NaN se_x gives NaN).
double SqrtStderr(double x, double se_x, double factor = 1.0, SqrtStderrAtZero at_zero = SqrtStderrAtZero::kNaN);

}  // namespace vgyro

#endif  // VGYRO_CORE_DELTA_METHOD_H_
