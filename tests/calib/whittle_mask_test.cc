// Frequency mask of the whittle fit (vgyro/calib/whittle_mask.h): a tone's bins and a filter's roll-off band
// are left out, so the white-noise level is recovered; a clean record loses nothing; the model file keeps the
// bands (and an older file without them still reads).
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "simulate_record.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/calib/whittle_mask.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

using testing::SimulateRecord;

CalibrationOptions WhittleCalibration(bool mask) {
  CalibrationOptions co;
  co.method = CalibrationMethod::kWhittle;
  co.require_identified_q = false;
  co.whittle.mask.enabled = mask;
  return co;
}

// A tone of amplitude amp_sigmas white-noise standard deviations at frac of the Nyquist frequency on gyro i.
void AddTone(const ArrayNoiseModel& model, int i, double amp_sigmas, double frac, GyroRecord* rec) {
  const double amp = amp_sigmas * std::sqrt(model.R_per_sample()(i, i));
  for (Eigen::Index k = 0; k < rec->samples.cols(); ++k) {
    rec->samples(i, k) += amp * std::sin(frac * M_PI * static_cast<double>(k) + 0.3);
  }
}

// |R_ii fitted - true| in units of the fit's reported standard error (after any inflation).
double RError(const CalibrationResult& r, const ArrayNoiseModel& model, int i) {
  return std::abs(r.whittle->r_d(i, i) - model.R_per_sample()(i, i)) / r.whittle->r_d_stderr(i, i);
}

// A strong tone (5 sigma of the white noise, at 0.37 of Nyquist) on gyro 0 of the 6-gyro array, N = 2^18.
// Unmasked, the tone's power goes into R_00: measured 13.6x the truth, 8.6 standard errors even after the chi2
// inflation (38.5). Masked, the tone's bin is left out for the whole array and every R_ii and Q_ii is within
// 3 standard errors of the truth (measured: R within 1.2), the spectral chi2 no longer inflates the errors,
// and the band reported holds the tone's frequency.
TEST(WhittleMask, ToneBinsAreLeftOutAndRIsRecovered) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  GyroRecord rec = SimulateRecord(model, 1 << 18, 21);
  AddTone(model, 0, 5.0, 0.37, &rec);
  const double f_tone = 0.37 * 0.5 / model.sample_period_s();
  auto masked = CalibrateRecord(rec, WhittleCalibration(true));
  ASSERT_TRUE(masked.ok()) << masked.status().message();
  auto plain = CalibrateRecord(rec, WhittleCalibration(false));
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  ASSERT_TRUE(masked->whittle && plain->whittle && masked->whittle_mask && plain->whittle_mask);

  EXPECT_GT(RError(*plain, model, 0), 3.0) << "the unmasked fit should carry the tone's bias";
  for (int i = 0; i < 6; ++i) {
    EXPECT_LT(RError(*masked, model, i), 3.0) << "R gyro " << i;
    EXPECT_LT(std::abs(masked->whittle->q_d(i, i) - model.Q_per_sample()(i, i)), 3.0 * masked->whittle->q_d_stderr(i, i))
        << "Q gyro " << i;
  }
  EXPECT_DOUBLE_EQ(masked->whittle_se_inflation, 1.0);
  EXPECT_GT(plain->whittle_se_inflation, 1.5);

  const WhittleMask& m = *masked->whittle_mask;
  EXPECT_TRUE(m.enabled);
  ASSERT_EQ(m.bands.size(), 1u);
  EXPECT_EQ(m.bands[0].kind, "line");
  EXPECT_LE(m.bands[0].low_hz, f_tone);
  EXPECT_GE(m.bands[0].high_hz, f_tone);
  EXPECT_LT(m.bins_kept, m.bins_total);
  EXPECT_EQ(m.bins_total - m.bins_kept, m.bands[0].num_bins);
  EXPECT_LT(m.frequencies_total - m.frequencies_kept, m.frequencies_total / 20);  // a few % of the spectrum
  EXPECT_EQ(m.colour_cutoff_hz, 0.0);
  EXPECT_FALSE(plain->whittle_mask->enabled);
  EXPECT_EQ(plain->whittle_mask->bins_kept, plain->whittle_mask->bins_total);

  // The model file says what was left out; the summary too.
  const FrequencyMaskInfo& fm = masked->model.fit_info().frequency_mask;
  EXPECT_TRUE(fm.computed && fm.enabled);
  ASSERT_EQ(fm.bands.size(), 1u);
  EXPECT_EQ(fm.bands[0].low_hz, m.bands[0].low_hz);
  EXPECT_NE(fm.bands[0].reason.find("spectral line on g0"), std::string::npos) << fm.bands[0].reason;
}

// A clean record: the mask leaves nothing out, and the fit is the unmasked one bit for bit (same efficiency).
// Seeds 1..4 at N = 2^18 (the false-mask rate over more seeds is in docs/calibration.md §9).
TEST(WhittleMask, CleanRecordsLoseNothing) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const GyroRecord rec = SimulateRecord(model, 1 << 18, seed);
    auto masked = CalibrateRecord(rec, WhittleCalibration(true));
    auto plain = CalibrateRecord(rec, WhittleCalibration(false));
    ASSERT_TRUE(masked.ok() && plain.ok());
    EXPECT_TRUE(masked->whittle_mask->bands.empty()) << "seed " << seed << ": " << DescribeMaskedBand(masked->whittle_mask->bands[0]);
    EXPECT_EQ(masked->whittle_mask->bins_kept, masked->whittle_mask->bins_total);
    EXPECT_EQ(masked->predicted_efficiency, plain->predicted_efficiency) << "seed " << seed;
    EXPECT_EQ((masked->whittle->r_d - plain->whittle->r_d).norm(), 0.0) << "seed " << seed;
  }
}

// An anti-aliasing filter: every gyro's rate through a 41-tap windowed-sinc low-pass at 0.3 fs (gain 1 below
// ~0.25 fs, falling to ~0 by 0.35 fs). The white-noise level the filter passes is R; unmasked, the missing power
// at the top pulls R down (measured: 43 % low, 26 standard errors); masked, the band above the roll-off is left
// out (one colour band, measured from 0.257 fs, after 3 fits) and every R_ii is within 3 standard errors of the
// truth (measured: within 1.8).
TEST(WhittleMask, FilterRollOffBandIsLeftOutAndRIsRecovered) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const GyroRecord raw = SimulateRecord(model, 1 << 18, 33);
  const int taps = 41, half = taps / 2;
  std::vector<double> h(taps);
  double sum = 0.0;
  for (int t = 0; t < taps; ++t) {
    const double x = t - half;
    const double sinc = x == 0 ? 2.0 * 0.3 : std::sin(2.0 * M_PI * 0.3 * x) / (M_PI * x);
    const double blackman = 0.42 - 0.5 * std::cos(2.0 * M_PI * t / (taps - 1)) + 0.08 * std::cos(4.0 * M_PI * t / (taps - 1));
    h[t] = sinc * blackman;
    sum += h[t];
  }
  for (double& v : h) v /= sum;  // unit gain at 0: the random walk and the white level below the roll-off pass
  GyroRecord rec = raw;
  rec.samples.resize(6, raw.samples.cols() - taps + 1);
  for (Eigen::Index k = 0; k < rec.samples.cols(); ++k) {
    Eigen::VectorXd acc = Eigen::VectorXd::Zero(6);
    for (int t = 0; t < taps; ++t) acc += h[t] * raw.samples.col(k + t);
    rec.samples.col(k) = acc;
  }
  auto masked = CalibrateRecord(rec, WhittleCalibration(true));
  auto plain = CalibrateRecord(rec, WhittleCalibration(false));
  ASSERT_TRUE(masked.ok() && plain.ok());
  const WhittleMask& m = *masked->whittle_mask;
  ASSERT_FALSE(m.bands.empty());
  EXPECT_EQ(m.bands.back().kind, "colour");
  const double fs = 1.0 / model.sample_period_s();
  EXPECT_GT(m.colour_cutoff_hz, 0.2 * fs);
  EXPECT_LT(m.colour_cutoff_hz, 0.3 * fs);
  EXPECT_FALSE(m.colour_capped);
  for (int i = 0; i < 6; ++i) {
    EXPECT_GT(RError(*plain, model, i), 3.0) << "unmasked R gyro " << i;
    EXPECT_LT(RError(*masked, model, i), 3.0) << "masked R gyro " << i;
  }
}

// fit.frequency_mask survives a round trip; a file without it (written before the mask) still reads, computed false.
TEST(WhittleMask, ModelFileKeepsTheBandsAndOlderFilesRead) {
  auto model = ArrayNoiseModel::Create(0.01, Eigen::MatrixXd::Identity(2, 2) * 1e-6, Eigen::MatrixXd::Identity(2, 2) * 1e-9);
  ASSERT_TRUE(model.ok());
  ModelFitInfo fi;
  fi.method = "whittle";
  fi.frequency_mask.computed = true;
  fi.frequency_mask.enabled = true;
  fi.frequency_mask.bins_total = 300;
  fi.frequency_mask.bins_kept = 280;
  fi.frequency_mask.frequencies_total = 1000000;
  fi.frequency_mask.frequencies_kept = 900000;
  fi.frequency_mask.colour_cutoff_hz = 41.5;
  fi.frequency_mask.bands.push_back({"line", 11.4, 11.6, 2, 4000, "spectral line on g0 at 11.5 Hz"});
  fi.frequency_mask.bands.push_back({"colour", 41.5, 50.0, 18, 96000, "short-tau colour"});
  model->set_fit_info(fi);
  const std::string text = ModelToJson(*model);
  auto back = ModelFromJson(text, "test");
  ASSERT_TRUE(back.ok()) << back.status().message();
  const FrequencyMaskInfo& fm = back->fit_info().frequency_mask;
  EXPECT_TRUE(fm.computed && fm.enabled);
  EXPECT_EQ(fm.bins_total, 300);
  EXPECT_EQ(fm.bins_kept, 280);
  EXPECT_EQ(fm.frequencies_kept, 900000);
  EXPECT_DOUBLE_EQ(fm.colour_cutoff_hz, 41.5);
  ASSERT_EQ(fm.bands.size(), 2u);
  EXPECT_EQ(fm.bands[0].kind, "line");
  EXPECT_DOUBLE_EQ(fm.bands[0].high_hz, 11.6);
  EXPECT_EQ(fm.bands[1].frequencies, 96000);
  EXPECT_EQ(fm.bands[1].reason, "short-tau colour");
  // An older file: the same without the key.
  const size_t at = text.find("\"frequency_mask\"");
  ASSERT_NE(at, std::string::npos);
  fi.frequency_mask = FrequencyMaskInfo();
  model->set_fit_info(fi);
  auto old = ModelFromJson(ModelToJson(*model), "old");
  ASSERT_TRUE(old.ok());
  EXPECT_FALSE(old->fit_info().frequency_mask.computed);
  EXPECT_EQ(ModelToJson(*model).find("\"frequency_mask\""), std::string::npos);
}

// The width rule: at least the Welch line's extent (3 fs / segment), wider for a louder line; a quiet line on a
// long record needs no leakage margin beyond it (leakage falls as 1 / nu^2 and faster past the taper's ramp).
TEST(WhittleMask, LineBandWidthRule) {
  WhittleSpectrum sp;
  sp.sample_period_s = 0.01;
  sp.num_samples = (1 << 20) + 1;
  sp.taper_fraction = 0.03;
  SpectralLine line;
  line.frequency_hz = 11.5;
  line.welch_segment_length = 4096;
  line.broadband_psd = 2e-6;
  line.power_rad2_per_s2 = 1e-10;
  const double welch = 3.0 * 100.0 / 4096;
  const double quiet = LineBandHalfWidthHz(sp, line, 0.01);
  EXPECT_GE(quiet, welch);
  EXPECT_LT(quiet, welch * 1.01);
  line.power_rad2_per_s2 = 1e-2;
  const double loud = LineBandHalfWidthHz(sp, line, 0.01);
  EXPECT_GT(loud, quiet * 1.01);
  EXPECT_LT(loud, 1.0);  // still a narrow band
}

}  // namespace
}  // namespace vgyro
