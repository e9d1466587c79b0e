// Segment-aware Allan statistics (vgyro/allan/segmented_allan.h): pooled kernels, the pooled estimate
// against the truth on a simulated record cut into segments with random bias offsets and gaps, the fit on
// it, naive joining for contrast, and the streaming accumulator.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/calib/segmented_calibrate.h"
#include "vgyro/core/units.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

// T = 0.01 s, three correlated gyros; per-sample white variance ~1e-6 (rad/s)^2, per-sample random-walk
// variance ~1e-10 (rad/s)^2, so tau0 = sqrt(3 R_d/Q_d) ~ 170 samples: segments of 3000-5000 samples identify
// both terms.
ArrayNoiseModel TestModel() {
  const double T = 0.01;
  Eigen::MatrixXd rd(3, 3), qd(3, 3);
  rd << 1.0, 0.3, 0.1, 0.3, 1.5, 0.2, 0.1, 0.2, 0.8;
  qd << 1.0, 0.4, 0.0, 0.4, 2.0, 0.5, 0.0, 0.5, 1.5;
  rd *= 1e-6;
  qd *= 1e-10;
  auto m = ArrayNoiseModel::Create(T, rd * T, qd / T, {"a", "b", "c"});
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  return *m;
}

struct CutRecord {
  GyroRecord full;                      // the samples as recorded, offsets added per segment, gaps included
  std::vector<SampleSegment> segments;  // the static pieces (the gaps between them are dropped)
  GyroRecord joined;                    // the segments concatenated as they are (offsets kept)
  GyroRecord joined_demeaned;           // the segments each de-meaned, then concatenated (docs/examples' awk)
};

// A record cut into `num_segments` pieces of random length [3000, 5000], separated by dropped stretches of
// [200, 1500] samples, each piece with its own random bias offset (30 white-noise sd per gyro).
CutRecord MakeCutRecord(const ArrayNoiseModel& model, int num_segments, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<std::int64_t> len(3000, 5000), gap(200, 1500);
  std::normal_distribution<double> normal(0.0, 1.0);
  CutRecord c;
  std::int64_t at = 0;
  for (int s = 0; s < num_segments; ++s) {
    at += gap(rng);
    const std::int64_t n = len(rng);
    c.segments.push_back({at, at + n});
    at += n;
  }
  const int g = model.num_gyros();
  SimulatorOptions so;
  so.seed = seed + 1;
  auto sim = ArraySimulator::Create(model, so);
  EXPECT_TRUE(sim.ok());
  c.full.samples.resize(g, at);
  sim->Generate(c.full.samples);
  c.full.sample_period_s = model.sample_period_s();
  c.full.gyro_names = model.gyro_names();
  const Eigen::VectorXd sd = model.R_per_sample().diagonal().cwiseSqrt();
  std::int64_t total = 0;
  for (const auto& seg : c.segments) {
    for (int i = 0; i < g; ++i) {
      c.full.samples.row(i).segment(seg.begin, seg.length()).array() += 30.0 * sd(i) * normal(rng);
    }
    total += seg.length();
  }
  c.joined = c.full;
  c.joined.samples.resize(g, total);
  c.joined_demeaned = c.joined;
  std::int64_t out = 0;
  for (const auto& seg : c.segments) {
    const Eigen::MatrixXd piece = c.full.samples.middleCols(seg.begin, seg.length());
    c.joined.samples.middleCols(out, seg.length()) = piece;
    c.joined_demeaned.samples.middleCols(out, seg.length()) = piece.colwise() - piece.rowwise().mean();
    out += seg.length();
  }
  return c;
}

// Largest |z| over the scales and entries (i <= j): z = (AC_ij - E[AC_ij]) / sd, sd from the kernel table
// under the true model.
double MaxAbsZ(const AllanCovarianceSet& set, const AllanKernelTable& table, const ArrayNoiseModel& model,
               double* worst_signed = nullptr) {
  const Eigen::MatrixXd rd = model.R_per_sample(), qd = model.Q_per_sample();
  double worst = 0.0;
  for (size_t k = 0; k < set.num_scales(); ++k) {
    const Eigen::MatrixXd mean = AllanCovarianceMean(rd, qd, set.m[k]);
    for (int i = 0; i < set.num_gyros(); ++i) {
      for (int j = i; j < set.num_gyros(); ++j) {
        const double sd = std::sqrt(AllanEntryCovariance(table.at(k, k), rd, qd, i, j, i, j));
        const double z = (set.ac[k](i, j) - mean(i, j)) / sd;
        if (std::abs(z) > std::abs(worst)) worst = z;
      }
    }
  }
  if (worst_signed != nullptr) *worst_signed = worst;
  return std::abs(worst);
}

TEST(SegmentedAllan, PooledKernelOfOneSegmentIsTheEstimatorKernel) {
  for (AllanEstimator est : {AllanEstimator::kOverlapping, AllanEstimator::kNonOverlapping}) {
    const CovarianceKernel a = PooledEstimatorKernel(est, {1000}, 4, 32);
    const CovarianceKernel b = EstimatorKernel(est, 1000, 4, 32);
    EXPECT_DOUBLE_EQ(a.c_r, b.c_r);
    EXPECT_DOUBLE_EQ(a.c_q, b.c_q);
    EXPECT_DOUBLE_EQ(a.c_x, b.c_x);
    // Two equal segments: weights 1/2 each, independent, so the variance halves.
    const CovarianceKernel two = PooledEstimatorKernel(est, {1000, 1000}, 4, 32);
    EXPECT_NEAR(two.c_r, 0.5 * b.c_r, 1e-12 * std::abs(b.c_r));
    EXPECT_NEAR(two.c_q, 0.5 * b.c_q, 1e-12 * std::abs(b.c_q));
    EXPECT_NEAR(two.c_x, 0.5 * b.c_x, 1e-12 * std::abs(b.c_x));
    // A segment too short for m = 300 (n < 2m) contributes nothing at that scale.
    const CovarianceKernel skip = PooledEstimatorKernel(est, {1000, 500}, 300, 300);
    const CovarianceKernel only = EstimatorKernel(est, 1000, 300, 300);
    EXPECT_DOUBLE_EQ(skip.c_r, only.c_r);
  }
  EXPECT_EQ(PooledTermCount(AllanEstimator::kOverlapping, {1000, 500}, 300), 1000 - 600 + 1);
  EXPECT_EQ(PooledTermCount(AllanEstimator::kNonOverlapping, {1000, 500}, 100), 9 + 4);
}

TEST(SegmentedAllan, PooledVarianceMatchesMonteCarlo) {
  // 600 replicates of a 1-gyro record of 6 segments (lengths 150..700), white + random walk (tau0 ~ 17
  // samples). The sample variance of the pooled AV over R replicates has relative standard error
  // sqrt((2 + kappa)/R), kappa the excess kurtosis of AV (12/edf for a scaled chi-square with edf = 2 E^2/Var
  // degrees of freedom, computed from the pooled kernel). Tolerance 4 SE per scale. The kernel of one
  // contiguous record of the same total length (what a naive join would assume) predicts a variance about
  // 3x smaller at m = 256 and fails the same check.
  const std::vector<std::int64_t> lengths = {150, 700, 300, 450, 200, 600};
  const std::vector<std::int64_t> m = {1, 4, 16, 64, 128, 256};
  const double rd = 1.0, qd = 0.01;
  Eigen::MatrixXd R = Eigen::MatrixXd::Constant(1, 1, rd), Q = Eigen::MatrixXd::Constant(1, 1, qd);
  auto model = ArrayNoiseModel::Create(1.0, R, Q, {"g"});
  ASSERT_TRUE(model.ok());
  std::int64_t total = 0;
  for (auto n : lengths) total += n;
  const int reps = 600;
  Eigen::MatrixXd av(reps, static_cast<Eigen::Index>(m.size()));
  for (int r = 0; r < reps; ++r) {
    SimulatorOptions so;
    so.seed = 1000 + static_cast<std::uint64_t>(r);
    auto sim = ArraySimulator::Create(*model, so);
    ASSERT_TRUE(sim.ok());
    GyroRecord rec;
    rec.samples.resize(1, total + 100 * static_cast<Eigen::Index>(lengths.size()));
    sim->Generate(rec.samples);
    rec.sample_period_s = 1.0;
    rec.gyro_names = {"g"};
    std::vector<SampleSegment> segs;
    std::int64_t at = 0;
    for (auto n : lengths) {
      at += 100;
      segs.push_back({at, at + n});
      at += n;
    }
    auto set = ComputeSegmentedAllanCovariance(rec, segs, AllanEstimator::kOverlapping, m, false);
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    for (size_t k = 0; k < m.size(); ++k) av(r, static_cast<Eigen::Index>(k)) = set->ac[k](0, 0);
  }
  const AllanKernelTable pooled = ComputePooledKernelTable(AllanEstimator::kOverlapping, lengths, m);
  const AllanKernelTable naive = ComputeKernelTable(AllanEstimator::kOverlapping, total, m);
  for (size_t k = 0; k < m.size(); ++k) {
    const Eigen::VectorXd x = av.col(static_cast<Eigen::Index>(k));
    const double mean = x.mean();
    const double var = (x.array() - mean).square().sum() / (reps - 1);
    const double want = AllanEntryCovariance(pooled.at(k, k), R, Q, 0, 0, 0, 0);
    const double expected_mean = AllanCovarianceMean(R, Q, m[k])(0, 0);
    EXPECT_NEAR(mean, expected_mean, 4.0 * std::sqrt(want / reps)) << "m = " << m[k];
    const double edf = 2.0 * expected_mean * expected_mean / want;
    const double tol = 4.0 * std::sqrt((2.0 + 12.0 / edf) / reps);
    EXPECT_NEAR(var / want, 1.0, tol) << "m = " << m[k] << ", edf " << edf;
    if (m[k] == 256) {
      // Measured: var / pooled 0.87, var / contiguous 2.94.
      const double naive_var = AllanEntryCovariance(naive.at(k, k), R, Q, 0, 0, 0, 0);
      EXPECT_GT(std::abs(var / naive_var - 1.0), tol) << "the contiguous kernel should not fit the segmented record";
    }
  }
}

TEST(SegmentedAllan, CutRecordMatchesTruthAndNaiveJoinsDoNot) {
  const ArrayNoiseModel model = TestModel();
  const CutRecord c = MakeCutRecord(model, 25, 77);
  const auto lengths = SegmentLengths(c.segments);
  auto m = MakeSegmentScales("octave", lengths, AllanEstimator::kOverlapping);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  ASSERT_GE(m->size(), 10u);  // up to m = 2048 (segments up to 5000 samples)
  auto seg = ComputeSegmentedAllanCovariance(c.full, c.segments, AllanEstimator::kOverlapping, *m);
  ASSERT_TRUE(seg.ok()) << seg.status().ToString();
  EXPECT_EQ(seg->segment_lengths, lengths);
  // Every scale and entry within 4.5 SE of the truth (two-sided Gaussian p = 6.8e-6 per entry, 66 entries:
  // family-wise < 5e-4; the SE is the exact pooled estimator covariance under the true model).
  const AllanKernelTable pooled = KernelTableForSet(*seg);
  EXPECT_LT(MaxAbsZ(*seg, pooled, model), 4.5);

  // Naive joins, analysed as one contiguous record: the offsets (joined) inflate the Allan variance at
  // every scale (measured: z = 77 at m = 2, > 10^4 at m = 64 .. 2048); the de-meaned join has jumps at the
  // junctions (the random walk's excursion inside each segment) that inflate the mid scales and its
  // de-meaning removes variance at the longest (measured for gyro a: z = +7.1 at m = 128, -2.5 at m = 2048).
  // Both fail the 4.5 SE check that the pooled estimate passes.
  const std::vector<std::int64_t> m_naive = *m;
  for (const GyroRecord* naive : {&c.joined, &c.joined_demeaned}) {
    auto set = ComputeAllanCovariance(*naive, AllanEstimator::kOverlapping, m_naive);
    ASSERT_TRUE(set.ok());
    const AllanKernelTable table = ComputeKernelTable(AllanEstimator::kOverlapping, naive->num_epochs(), m_naive);
    EXPECT_GT(MaxAbsZ(*set, table, model), naive == &c.joined ? 1000.0 : 4.5);
  }

  // The fit: the joint fit on the pooled statistics recovers every gyro's ARW and RRW within 3.5 of its
  // standard errors (the fit's SEs, from the pooled estimator covariance; 6 figures, two-sided p = 4.7e-4
  // each). On the naive join with offsets the RRW is off by more than 10 SE for some gyro.
  // The model's white noise is correlated across gyros, so the true family is the full-R joint fit; the
  // default diagonal R is a misfit here (chi2/dof 134, tests/calib/segmented_adequacy_test.cc) and would
  // inflate every standard error.
  CalibrationOptions opt;
  opt.joint.full_r = true;
  auto fit = CalibrateAllanSet(*seg, opt);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  ASSERT_TRUE(fit->adequacy.has_value());
  EXPECT_TRUE(fit->adequacy->adequate) << fit->adequacy->Summary(seg->gyro_names);
  auto direct = CalibrateSegmentedRecord(c.full, c.segments, opt);
  ASSERT_TRUE(direct.ok()) << direct.status().ToString();
  {
    // The consuming call (the record's storage reused for the Allan statistics): bit-identical, record released.
    // Also on angle input (the angles' running sum of the rates; differenced first, then consumed).
    GyroRecord angle = c.full;
    angle.kind = InputKind::kAngle;
    for (Eigen::Index k = 1; k < angle.samples.cols(); ++k) {
      angle.samples.col(k) = angle.samples.col(k - 1) + angle.samples.col(k) * angle.sample_period_s;
    }
    auto direct_angle = CalibrateSegmentedRecord(angle, c.segments, opt);
    ASSERT_TRUE(direct_angle.ok()) << direct_angle.status().ToString();
    for (const GyroRecord* in : {&c.full, static_cast<const GyroRecord*>(&angle)}) {
      GyroRecord consumed = *in;
      auto got = CalibrateSegmentedRecordConsuming(&consumed, c.segments, opt);
      ASSERT_TRUE(got.ok()) << got.status().ToString();
      EXPECT_EQ(consumed.samples.size(), 0);
      const CalibrationResult& want = in == &angle ? *direct_angle : *direct;
      EXPECT_TRUE(got->model.R_rad2_per_s() == want.model.R_rad2_per_s());  // == : bit for bit
      EXPECT_TRUE(got->model.Q_rad2_per_s3() == want.model.Q_rad2_per_s3());
      ASSERT_EQ(got->acov.num_scales(), want.acov.num_scales());
      for (size_t k = 0; k < want.acov.num_scales(); ++k) EXPECT_TRUE(got->acov.ac[k] == want.acov.ac[k]) << k;
    }
  }
  const Eigen::MatrixXd R = model.R_rad2_per_s(), Q = model.Q_rad2_per_s3();
  for (int i = 0; i < 3; ++i) {
    const auto& gc = fit->gyros[static_cast<size_t>(i)];
    ASSERT_TRUE(gc.q_identified) << gc.name;
    const double arw = PsdToArwDegPerSqrtH(R(i, i)), rrw = PsdToRrwDegPerHPerSqrtH(Q(i, i));
    EXPECT_NEAR(gc.arw_deg_per_sqrt_h, arw, 3.5 * gc.arw_stderr_deg_per_sqrt_h) << gc.name;
    EXPECT_NEAR(gc.rrw_deg_per_h_per_sqrt_h, rrw, 3.5 * gc.rrw_stderr_deg_per_h_per_sqrt_h) << gc.name;
    EXPECT_DOUBLE_EQ(direct->gyros[static_cast<size_t>(i)].rrw_deg_per_h_per_sqrt_h, gc.rrw_deg_per_h_per_sqrt_h);
  }
  CalibrationOptions lax = opt;
  lax.require_identified_q = false;
  auto naive_fit = CalibrateRecord(c.joined, lax);
  ASSERT_TRUE(naive_fit.ok()) << naive_fit.status().ToString();
  double worst_rrw_z = 0.0;
  for (int i = 0; i < 3; ++i) {
    const auto& gc = naive_fit->gyros[static_cast<size_t>(i)];
    const double rrw = PsdToRrwDegPerHPerSqrtH(Q(i, i));
    const double se = std::max(gc.rrw_stderr_deg_per_h_per_sqrt_h, 1e-300);
    worst_rrw_z = std::max(worst_rrw_z, std::abs(gc.rrw_deg_per_h_per_sqrt_h - rrw) / se);
  }
  EXPECT_GT(worst_rrw_z, 10.0);
}

TEST(SegmentedAllan, StreamingAccumulatorEqualsBatch) {
  const ArrayNoiseModel model = TestModel();
  const CutRecord c = MakeCutRecord(model, 6, 5);
  auto m = MakeSegmentScales("octave", SegmentLengths(c.segments), AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(m.ok());
  auto batch = ComputeSegmentedAllanCovariance(c.full, c.segments, AllanEstimator::kNonOverlapping, *m);
  ASSERT_TRUE(batch.ok()) << batch.status().ToString();
  SegmentedOctaveAccumulator acc(3, model.sample_period_s());
  std::mt19937_64 rng(9);
  std::uniform_int_distribution<Eigen::Index> chunk(1, 700);
  for (const auto& seg : c.segments) {
    for (std::int64_t at = seg.begin; at < seg.end;) {
      const Eigen::Index n = std::min<Eigen::Index>(chunk(rng), seg.end - at);
      ASSERT_TRUE(acc.Push(c.full.samples.middleCols(at, n)).ok());
      at += n;
    }
    ASSERT_TRUE(acc.EndSegment().ok());
  }
  auto stream = acc.Finish();
  ASSERT_TRUE(stream.ok()) << stream.status().ToString();
  ASSERT_EQ(stream->m, batch->m);
  EXPECT_EQ(stream->count, batch->count);
  EXPECT_EQ(stream->segment_lengths, batch->segment_lengths);
  for (size_t k = 0; k < batch->num_scales(); ++k) EXPECT_EIGEN_NEAR(stream->ac[k], batch->ac[k], 1e-9, 0.0);
  // Errors: a scale no segment supports.
  EXPECT_FALSE(ComputeSegmentedAllanCovariance(c.full, c.segments, AllanEstimator::kNonOverlapping, {8192}).ok());
  EXPECT_FALSE(ComputeSegmentedAllanCovariance(c.full, {{10, 5}}, AllanEstimator::kNonOverlapping, {2}).ok());
}

}  // namespace
}  // namespace vgyro
