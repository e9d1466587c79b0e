#include "vgyro/calib/scale_screen.h"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <fftw3.h>

#include "fftw_planner.h"
#include "fit_internal.h"
#include "vgyro/allan/allan.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

// One real-to-complex FFTW plan of length L with its own input and output buffers, made once per Welch pass
// (FFTW_ESTIMATE: no timing runs, so the same plan, and the same numbers, every time) and run on every
// segment of every series. ok() is false when FFTW could not allocate or plan.
class WelchFft {
 public:
  explicit WelchFft(int L)
      : L_(L), in_(fftw_alloc_real(static_cast<size_t>(L))), out_(fftw_alloc_complex(static_cast<size_t>(L / 2 + 1))) {
    if (in_ == nullptr || out_ == nullptr) return;
    std::lock_guard<std::mutex> lock(calib_internal::FftwPlannerMutex());
    plan_ = fftw_plan_dft_r2c_1d(L, in_, out_, FFTW_ESTIMATE);
  }
  ~WelchFft() {
    if (plan_ != nullptr) {
      std::lock_guard<std::mutex> lock(calib_internal::FftwPlannerMutex());
      fftw_destroy_plan(plan_);
    }
    if (in_ != nullptr) fftw_free(in_);
    if (out_ != nullptr) fftw_free(out_);
  }
  WelchFft(const WelchFft&) = delete;
  WelchFft& operator=(const WelchFft&) = delete;
  bool ok() const { return plan_ != nullptr; }
  double* input() { return in_; }
  // Transforms the input and adds |X_k|^2, k = 0..L/2, to p.
  void AddPower(double* p) {
    fftw_execute(plan_);
    for (int k = 0; k <= L_ / 2; ++k) p[k] += out_[k][0] * out_[k][0] + out_[k][1] * out_[k][1];
  }

 private:
  int L_;
  double* in_;
  fftw_complex* out_;
  fftw_plan plan_ = nullptr;
};

// Hann window of length L and the sum of its squares.
std::vector<double> HannWindow(int L, double* w2) {
  std::vector<double> w(static_cast<size_t>(L));
  *w2 = 0.0;
  for (int i = 0; i < L; ++i) {
    w[static_cast<size_t>(i)] = 0.5 - 0.5 * std::cos(2.0 * M_PI * i / L);
    *w2 += w[static_cast<size_t>(i)] * w[static_cast<size_t>(i)];
  }
  return w;
}

// Adds the Welch periodogram sums (|FFT|^2 of the de-meaned, windowed segments; Hann, 50 % overlap,
// segment L) of the g series x[t * stride + i] (i < g, t < n; stride >= g) to (*sums)[i] (L / 2 + 1 bins
// each) and the number of segments to *s. The segments are taken in record order and all g series of a
// segment are transformed together, so a column-major record (stride = g) is read block by block, not
// once per gyro with stride g. No segment when n < L.
void WelchAccumulate(const double* x, int g, std::int64_t n, std::int64_t stride, int L, WelchFft* fft,
                     const std::vector<double>& w, std::vector<std::vector<double>>* sums, int* s) {
  double* buf = fft->input();
  // The segment of all g series, series by series (one sequential read of the record's block).
  // Series j at blk + j ld: ld = L + 8, since rows a large power of two apart map to the same cache sets, and
  // writing more such rows at once than the cache has ways (28 gyros) evicted each other's lines on every sample.
  const size_t ld = static_cast<size_t>(L) + 8;
  std::vector<double> blk(static_cast<size_t>(g) * ld);
  // Each series' sum, added in time order as the block is read (g independent chains of additions instead of
  // one chain per series after it: the same sums).
  std::vector<double> sum(static_cast<size_t>(g));
  for (std::int64_t start = 0; start + L <= n; start += L / 2, ++*s) {
    std::fill(sum.begin(), sum.end(), 0.0);
    for (int i = 0; i < L; ++i) {
      const double* xt = x + (start + i) * stride;
      for (int j = 0; j < g; ++j) {
        blk[static_cast<size_t>(j) * ld + static_cast<size_t>(i)] = xt[j];
        sum[static_cast<size_t>(j)] += xt[j];
      }
    }
    for (int j = 0; j < g; ++j) {
      const double* xj = blk.data() + static_cast<size_t>(j) * ld;
      const double mean = sum[static_cast<size_t>(j)] / L;
      for (int i = 0; i < L; ++i) buf[i] = (xj[i] - mean) * w[static_cast<size_t>(i)];
      fft->AddPower((*sums)[static_cast<size_t>(j)].data());
    }
  }
}

// The sums of WelchAccumulate over s segments to one-sided PSDs ((unit)^2/Hz) at fs; psd[i] empty and
// segments 0 when s = 0.
void WelchFinish(double fs, double w2, int s, std::vector<std::vector<double>>* psd, std::vector<int>* segments) {
  for (size_t j = 0; j < psd->size(); ++j) {
    std::vector<double>& p = (*psd)[j];
    (*segments)[j] = s;
    if (s == 0) {
      p.clear();
      continue;
    }
    const double scale = 2.0 / (fs * w2 * s);
    for (auto& v : p) v *= scale;
  }
}

// One-sided Welch PSDs ((unit)^2/Hz), Hann window, 50 % overlap, segment L, of the g series
// x[t * stride + i] (i < g, t < n; stride >= g), at fs. psd[i] empty (segments 0) when n < L.
Status WelchPsds(const double* x, int g, std::int64_t n, std::int64_t stride, double fs, int L,
                 std::vector<std::vector<double>>* psd, std::vector<int>* segments) {
  double w2 = 0.0;
  const std::vector<double> w = HannWindow(L, &w2);
  WelchFft fft(L);
  if (!fft.ok()) return InternalError("scale screen: FFTW could not make a plan of length " + std::to_string(L));
  for (int j = 0; j < g; ++j) (*psd)[static_cast<size_t>(j)].assign(static_cast<size_t>(L / 2 + 1), 0.0);
  int s = 0;
  // From 8 windows on, the second half of the windows goes to a second thread (its own plan and sums, added
  // at the end). The split depends on the record only, not on the machine: the same numbers everywhere.
  const std::int64_t windows = n < L ? 0 : (n - L) / (L / 2) + 1;
  const std::int64_t half = windows >= 8 ? windows / 2 : 0;
  if (half == 0) {
    WelchAccumulate(x, g, n, stride, L, &fft, w, psd, &s);
  } else {
    WelchFft fft2(L);
    if (!fft2.ok()) return InternalError("scale screen: FFTW could not make a plan of length " + std::to_string(L));
    std::vector<std::vector<double>> sums2(static_cast<size_t>(g),
                                           std::vector<double>(static_cast<size_t>(L / 2 + 1), 0.0));
    const std::int64_t offset = half * (L / 2);  // the first sample of window `half`
    int s2 = 0;
    std::thread th([&] { WelchAccumulate(x + offset * stride, g, n - offset, stride, L, &fft2, w, &sums2, &s2); });
    WelchAccumulate(x, g, offset - L / 2 + L, stride, L, &fft, w, psd, &s);  // windows 0 .. half - 1
    th.join();
    s += s2;
    for (int j = 0; j < g; ++j) {
      std::vector<double>& p = (*psd)[static_cast<size_t>(j)];
      const std::vector<double>& q = sums2[static_cast<size_t>(j)];
      for (size_t k = 0; k < p.size(); ++k) p[k] += q[k];
    }
  }
  WelchFinish(fs, w2, s, psd, segments);
  return OkStatus();
}

// Welch windows of length L (50 % overlap) inside a segment of n samples.
std::int64_t WelchWindowsIn(std::int64_t n, int L) { return n < L ? 0 : (n - L) / (L / 2) + 1; }

// Upper bound of the AV of a tone A sin(2 pi f t) over tau >= the given one: A^2 sin^4(x)/x^2 with
// x = pi f tau, bounded by its value at x <= pi/2 (increasing there) and by 1/x^2 beyond.
double ToneAvBound(double a2, double f, double tau) {
  const double x = M_PI * f * tau;
  if (x <= M_PI / 2) {
    const double s = std::sin(x);
    return a2 * s * s * s * s / (x * x);
  }
  return a2 / (x * x);
}

// The colour rule on each gyro's first-difference autocovariances (screen->colour[i].gamma_d), with the
// autocovariance of terms[i] subtracted when given: sets rho_d, largest_lag, kappa and adds the
// exclusions to screen->excluded / reasons.
void ApplyColourRule(ScaleScreen* screen, const AllanCovarianceSet& set, const std::vector<double>& sd_rel,
                     const std::vector<ExtraNoiseTerms>& terms, const ScaleScreenOptions& options,
                     const std::vector<std::string>& names) {
  const size_t K = set.num_scales();
  const double T = set.sample_period_s;
  const double sqn = std::sqrt(static_cast<double>(screen->num_differences));
  for (size_t i = 0; i < screen->colour.size(); ++i) {
    GyroColour& c = screen->colour[i];
    c.rho_d.clear();
    c.largest_lag = 0;
    c.max_abs_z = 0.0;
    c.kappa = 0.0;
    c.kappa_estimable = true;
    c.terms_subtracted = false;
    if (c.gamma_d.empty() || !(c.gamma_d[0] > 0.0)) continue;
    const int L = static_cast<int>(c.gamma_d.size()) - 1;
    // gam: the part of the autocovariance the fitted family (R, Q) must explain; the significance is
    // measured against the whole variance gamma_d(0) (Bartlett), which the terms' part only raises.
    std::vector<double> gam = c.gamma_d;
    const bool has_terms = i < terms.size() && terms[i].any();
    if (has_terms) {
      for (int l = 0; l <= L; ++l) {
        gam[static_cast<size_t>(l)] -= TermsDifferenceAutocovariance(terms[i], l, T);
      }
      c.terms_subtracted = true;
    }
    const double g0 = c.gamma_d[0];
    // The white noise's share of the lag-0 variance sets the lag-1 expectation -1/2 (of that share).
    const double w0 = has_terms ? std::max(gam[0], 0.0) : g0;
    for (int l = 1; l <= L; ++l) {
      const double rho = gam[static_cast<size_t>(l)] / g0;
      c.rho_d.push_back(rho);
      const double z =
          l == 1 ? (rho + 0.5 * w0 / g0) * sqn / std::sqrt(0.5) : rho * sqn / std::sqrt(1.5);
      c.max_abs_z = std::max(c.max_abs_z, std::fabs(z));
      if (std::fabs(z) > options.z_threshold) c.largest_lag = l;
    }
    if (c.largest_lag == 0) continue;
    double s2 = 0.0, s3 = 0.0;
    for (int l = 1; l <= c.largest_lag + 1 && l <= L; ++l) {
      const double gl = gam[static_cast<size_t>(l)], dl = l;
      s2 += dl * dl * gl;
      s3 += (dl * dl * dl - dl) * gl;
    }
    const double r_eff = -s2;                 // R_eff = -sum l^2 gamma_d(l)
    const double sum_lgam = -s3 / 6.0;        // sum l gamma(l)
    c.kappa = r_eff > 0.0 ? -3.0 * sum_lgam / r_eff : 0.0;
    c.kappa_estimable = r_eff > 0.0;
    for (size_t k = 0; k < K; ++k) {
      const double m = static_cast<double>(set.m[k]);
      const bool short_m = m <= c.largest_lag;
      if (short_m || std::fabs(c.kappa) / m > options.bias_fraction * sd_rel[k]) {
        std::ostringstream os;
        os.precision(3);
        os << "short-tau coloured noise on " << names[i] << " (first-difference autocorrelation significant up to lag "
           << c.largest_lag << (c.largest_lag == L ? " (the longest tested: the memory may be longer)" : "")
           << (has_terms ? " after the fitted terms" : "") << ", relative AV bias ";
        if (c.kappa_estimable) {
          os << c.kappa / m;
        } else {
          os << "not estimable (no positive white level within the coloured lags)";
        }
        os << ")";
        const std::string why = os.str();
        if (!screen->excluded[k]) {
          screen->excluded[k] = true;
          screen->reasons[k] = why;
        } else if (screen->reasons[k].find(why) == std::string::npos) {
          screen->reasons[k] += "; " + why;
        }
      }
    }
  }
}

std::vector<double> RelativeWhiteSd(const AllanCovarianceSet& set) {
  std::vector<double> sd_rel(set.num_scales());
  if (set.segment_lengths.empty()) {
    // Only the diagonal is needed: the table's entries (k, k) are these kernels (ComputeKernelTable).
    for (size_t k = 0; k < sd_rel.size(); ++k) {
      const double c_r = EstimatorKernel(set.estimator, set.num_samples, set.m[k], set.m[k]).c_r;
      sd_rel[k] = static_cast<double>(set.m[k]) * std::sqrt(std::max(c_r, 0.0));
    }
    return sd_rel;
  }
  const calib_internal::KernelMatrices km = calib_internal::MakeKernelMatrices(set, false);
  for (size_t k = 0; k < sd_rel.size(); ++k) {
    sd_rel[k] = static_cast<double>(set.m[k]) * std::sqrt(std::max(km.c_r(k, k), 0.0));
  }
  return sd_rel;
}

}  // namespace

Status ScaleScreenOptions::Validate() const {
  if (max_lag < 2) return InvalidArgumentError("scale screen: max_lag must be >= 2");
  if (!(z_threshold > 0)) return InvalidArgumentError("scale screen: z_threshold must be > 0");
  if (segment_length < 64 || (segment_length & (segment_length - 1)) != 0) {
    return InvalidArgumentError("scale screen: segment_length must be a power of two >= 64");
  }
  if (median_half_width < 2) return InvalidArgumentError("scale screen: median_half_width must be >= 2");
  if (!(line_false_alarm > 0 && line_false_alarm < 1)) {
    return InvalidArgumentError("scale screen: line_false_alarm must be in (0, 1)");
  }
  if (!(bias_fraction > 0)) return InvalidArgumentError("scale screen: bias_fraction must be > 0");
  return OkStatus();
}

int ScaleScreen::num_excluded() const {
  return static_cast<int>(std::count(excluded.begin(), excluded.end(), true));
}

AllanCovarianceSet DropScales(const AllanCovarianceSet& set, const std::vector<bool>& excluded) {
  AllanCovarianceSet out = set;
  out.m.clear();
  out.ac.clear();
  out.count.clear();
  for (size_t k = 0; k < set.m.size(); ++k) {
    if (k < excluded.size() && excluded[k]) continue;
    out.m.push_back(set.m[k]);
    out.ac.push_back(set.ac[k]);
    if (k < set.count.size()) out.count.push_back(set.count[k]);
  }
  return out;
}

StatusOr<ScaleScreenRecordStats> ScreenRecordStats(const GyroRecord& record, const ScaleScreenOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const int g = record.num_gyros();
  const double T = record.sample_period_s, fs = 1.0 / T;
  const bool angle = record.kind == InputKind::kAngle;
  if (angle && record.num_epochs() < 2) return InvalidArgumentError("scale screen: record too short");
  // Rate samples (angle records differenced, one gyro at a time: a row, not a copy of the record).
  // Rate input is used where it lies (no copy of the record).
  const std::int64_t n = angle ? record.num_epochs() - 1 : record.num_epochs();
  ScaleScreenRecordStats rs;
  rs.num_gyros = g;
  rs.num_rate_samples = n;
  rs.sample_period_s = T;
  rs.gyro_names = record.gyro_names;
  rs.segment_length = options.segment_length;
  rs.max_lag = options.max_lag;
  rs.psd.resize(static_cast<size_t>(g));
  rs.psd_segments.assign(static_cast<size_t>(g), 0);
  rs.gamma_d.resize(static_cast<size_t>(g));
  const int seg = options.segment_length;
  const int L = static_cast<int>(std::min<std::int64_t>(options.max_lag, std::max<std::int64_t>(n / 16, 2)));
  Eigen::VectorXd differenced;
  // Rate records: all gyros' periodograms in one pass over the record (WelchPsds); angle records: one
  // differenced row at a time.
  if (!angle && n >= 2 * seg) {
    VGYRO_RETURN_IF_ERROR(
        WelchPsds(record.samples.data(), g, n, record.samples.rows(), fs, seg, &rs.psd, &rs.psd_segments));
  }
  for (int i = 0; i < g; ++i) {
    const size_t ii = static_cast<size_t>(i);
    const double* x = record.samples.data() + i;
    Eigen::Index stride = record.samples.rows();
    if (angle) {
      differenced = (record.samples.row(i).tail(n) - record.samples.row(i).head(n)).transpose() / T;
      x = differenced.data();
      stride = 1;
    }
    const Eigen::Map<const Eigen::VectorXd, 0, Eigen::InnerStride<>> rate(x, n, Eigen::InnerStride<>(stride));
    if (angle && n >= 2 * seg) {
      std::vector<std::vector<double>> one(1);
      std::vector<int> one_segments(1, 0);
      VGYRO_RETURN_IF_ERROR(WelchPsds(x, 1, n, stride, fs, seg, &one, &one_segments));
      rs.psd[ii] = std::move(one[0]);
      rs.psd_segments[ii] = one_segments[0];
    }
    // The autocovariances of the first differences, needed where no usable periodogram replaces them.
    const bool has_psd = !rs.psd[ii].empty() && rs.psd_segments[ii] >= 4;
    if (n > 4 * L + 2 && !has_psd) {
      Eigen::VectorXd d = rate.tail(n - 1) - rate.head(n - 1);
      d.array() -= d.mean();
      const Eigen::Index nd = d.size();
      std::vector<double>& gam = rs.gamma_d[ii];
      gam.resize(static_cast<size_t>(L + 1));
      for (int l = 0; l <= L; ++l) gam[static_cast<size_t>(l)] = d.head(nd - l).dot(d.tail(nd - l)) / static_cast<double>(nd);
    }
  }
  return rs;
}

struct ScreenStatsAccumulator::Impl {
  ScaleScreenRecordStats rs;  // names, period, options; psd filled by Finish
  int L = 0;                  // Welch segment
  double w2 = 0.0;
  std::vector<double> window;
  std::unique_ptr<WelchFft> fft[2];
  std::vector<std::vector<double>> sums[2];  // the two threads' sums (added at the end)
  int windows[2] = {0, 0};
  std::vector<double> pending;  // epochs not yet past a window start, g per epoch
  std::int64_t pending_epochs = 0;

  // The windows that start in pending (all with `all`, else only while 16 segments have gathered), half on a
  // second thread, and the epochs before the next window start dropped.
  void Window(bool all) {
    const int g = rs.num_gyros;
    const std::int64_t hop = L / 2;
    if (pending_epochs < L || (!all && pending_epochs < 16 * static_cast<std::int64_t>(L))) return;
    const std::int64_t nw = (pending_epochs - L) / hop + 1;
    const std::int64_t half = nw / 2;
    const double* x = pending.data();
    if (half > 0) {
      const std::int64_t off = half * hop;
      std::thread th([&] { WelchAccumulate(x + off * g, g, pending_epochs - off, g, L, fft[1].get(), window, &sums[1], &windows[1]); });
      WelchAccumulate(x, g, (half - 1) * hop + L, g, L, fft[0].get(), window, &sums[0], &windows[0]);
      th.join();
    } else {
      WelchAccumulate(x, g, pending_epochs, g, L, fft[0].get(), window, &sums[0], &windows[0]);
    }
    const std::int64_t used = nw * hop;
    std::copy(pending.begin() + used * g, pending.begin() + pending_epochs * g, pending.begin());
    pending_epochs -= used;
  }
};

ScreenStatsAccumulator::ScreenStatsAccumulator() = default;
ScreenStatsAccumulator::~ScreenStatsAccumulator() = default;

StatusOr<std::unique_ptr<ScreenStatsAccumulator>> ScreenStatsAccumulator::Create(std::vector<std::string> gyro_names,
                                                                                double sample_period_s,
                                                                                const ScaleScreenOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (gyro_names.empty()) return InvalidArgumentError("scale screen: no gyros");
  if (!(sample_period_s > 0.0) || !std::isfinite(sample_period_s)) {
    return InvalidArgumentError("scale screen: sample period must be finite and > 0");
  }
  std::unique_ptr<ScreenStatsAccumulator> a(new ScreenStatsAccumulator());
  a->impl_ = std::make_unique<Impl>();
  Impl& m = *a->impl_;
  const int g = static_cast<int>(gyro_names.size());
  m.rs.num_gyros = g;
  m.rs.sample_period_s = sample_period_s;
  m.rs.gyro_names = std::move(gyro_names);
  m.rs.segment_length = options.segment_length;
  m.rs.max_lag = options.max_lag;
  m.L = options.segment_length;
  m.window = HannWindow(m.L, &m.w2);
  for (int t = 0; t < 2; ++t) {
    m.fft[t] = std::make_unique<WelchFft>(m.L);
    if (!m.fft[t]->ok()) {
      return InternalError("scale screen: FFTW could not make a plan of length " + std::to_string(m.L));
    }
    m.sums[t].assign(static_cast<size_t>(g), std::vector<double>(static_cast<size_t>(m.L / 2 + 1), 0.0));
  }
  m.pending.resize(static_cast<size_t>(g) * 17 * static_cast<size_t>(m.L));
  return a;
}

Status ScreenStatsAccumulator::Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk) {
  Impl& m = *impl_;
  const int g = m.rs.num_gyros;
  if (chunk.rows() != g) {
    return InvalidArgumentError("scale screen: a chunk of " + std::to_string(chunk.rows()) + " rows for " +
                                std::to_string(g) + " gyros");
  }
  for (Eigen::Index k = 0; k < chunk.cols();) {
    // Into pending as far as it has room (it holds 17 segments; Window leaves fewer than one).
    const std::int64_t room = static_cast<std::int64_t>(m.pending.size()) / g - m.pending_epochs;
    const Eigen::Index take = static_cast<Eigen::Index>(std::min<std::int64_t>(room, chunk.cols() - k));
    Eigen::Map<Eigen::MatrixXd>(m.pending.data() + m.pending_epochs * g, g, take) = chunk.middleCols(k, take);
    m.pending_epochs += take;
    k += take;
    m.rs.num_rate_samples += take;
    m.Window(false);
  }
  return OkStatus();
}

StatusOr<ScaleScreenRecordStats> ScreenStatsAccumulator::Finish() {
  Impl& m = *impl_;
  m.Window(true);
  ScaleScreenRecordStats rs = std::move(m.rs);
  const int g = rs.num_gyros;
  const std::int64_t n = rs.num_rate_samples;
  rs.psd.assign(static_cast<size_t>(g), {});
  rs.psd_segments.assign(static_cast<size_t>(g), 0);
  rs.gamma_d.assign(static_cast<size_t>(g), {});
  if (n >= 2 * static_cast<std::int64_t>(m.L)) {  // ScreenRecordStats' rule for a periodogram
    for (int j = 0; j < g; ++j) {
      std::vector<double>& p = m.sums[0][static_cast<size_t>(j)];
      const std::vector<double>& q = m.sums[1][static_cast<size_t>(j)];
      for (size_t k = 0; k < p.size(); ++k) p[k] += q[k];
      rs.psd[static_cast<size_t>(j)] = std::move(p);
    }
    WelchFinish(1.0 / rs.sample_period_s, m.w2, m.windows[0] + m.windows[1], &rs.psd, &rs.psd_segments);
  }
  const int lag = static_cast<int>(std::min<std::int64_t>(rs.max_lag, std::max<std::int64_t>(n / 16, 2)));
  const bool has_psd = !rs.psd.empty() && !rs.psd[0].empty() && rs.psd_segments[0] >= 4;
  if (n > 4 * lag + 2 && !has_psd) {
    return FailedPreconditionError("scale screen: a record of " + std::to_string(n) +
                                   " samples needs the autocovariances of its first differences, which a "
                                   "streamed record does not give (ScreenRecordStats of the whole record does)");
  }
  return rs;
}

StatusOr<ScaleScreenRecordStats> ScreenSegmentedRecordStats(const GyroRecord& record,
                                                            const std::vector<SampleSegment>& segments,
                                                            const ScaleScreenOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (record.kind == InputKind::kAngle) {
    // Differenced first; an angle segment [b, e) is the rate segment [b, e - 1).
    std::vector<SampleSegment> rate_segments;
    for (SampleSegment r : segments) {
      r.end -= 1;
      rate_segments.push_back(r);
    }
    return ScreenSegmentedRecordStats(record.AsRate(), rate_segments, options);
  }
  const int g = record.num_gyros();
  const double T = record.sample_period_s, fs = 1.0 / T;
  const std::int64_t epochs = record.num_epochs();
  std::vector<SampleSegment> segs;
  for (const SampleSegment& sg : segments) {
    if (sg.begin < 0 || sg.end > epochs) {
      return InvalidArgumentError("scale screen: a segment lies outside the record");
    }
    if (sg.length() < 1) continue;
    if (!segs.empty() && sg.begin < segs.back().end) {
      return InvalidArgumentError("scale screen: segments must be disjoint and increasing");
    }
    segs.push_back(sg);
  }
  ScaleScreenRecordStats rs;
  rs.num_gyros = g;
  rs.sample_period_s = T;
  rs.gyro_names = record.gyro_names;
  rs.max_lag = options.max_lag;
  rs.num_segments = static_cast<int>(segs.size());
  rs.psd.resize(static_cast<size_t>(g));
  rs.psd_segments.assign(static_cast<size_t>(g), 0);
  rs.gamma_d.resize(static_cast<size_t>(g));
  std::int64_t n = 0;
  for (const SampleSegment& sg : segs) n += sg.length();
  rs.num_rate_samples = n;
  const std::int64_t stride = record.samples.rows();
  // The Welch window: the largest power of two <= segment_length (>= 64) whose window-holding segments
  // carry at least half of the samples and give at least 4 windows.
  int win = 0;
  for (int L = options.segment_length; L >= 64; L /= 2) {
    std::int64_t covered = 0, windows = 0;
    for (const SampleSegment& sg : segs) {
      const std::int64_t k = WelchWindowsIn(sg.length(), L);
      if (k > 0) covered += sg.length();
      windows += k;
    }
    if (windows >= 4 && 2 * covered >= n) {
      win = L;
      break;
    }
  }
  rs.segment_length = win > 0 ? win : options.segment_length;
  std::int64_t welch_diffs = 0;
  if (win > 0) {
    double w2 = 0.0;
    const std::vector<double> w = HannWindow(win, &w2);
    WelchFft fft(win);
    if (!fft.ok()) return InternalError("scale screen: FFTW could not make a plan of length " + std::to_string(win));
    for (int j = 0; j < g; ++j) rs.psd[static_cast<size_t>(j)].assign(static_cast<size_t>(win / 2 + 1), 0.0);
    int S = 0;
    for (const SampleSegment& sg : segs) {
      if (sg.length() < win) continue;  // shorter than one window: skipped
      ++rs.welch_segments_used;
      welch_diffs += sg.length() - 1;
      WelchAccumulate(record.samples.data() + sg.begin * stride, g, sg.length(), stride, win, &fft, w, &rs.psd, &S);
    }
    WelchFinish(fs, w2, S, &rs.psd, &rs.psd_segments);
  }
  // The autocovariances of the first differences (within segments), where no usable periodogram replaces them.
  const int L = static_cast<int>(std::min<std::int64_t>(options.max_lag, std::max<std::int64_t>(n / 16, 2)));
  const bool has_psd = g > 0 && !rs.psd[0].empty() && rs.psd_segments[0] >= 4;
  if (has_psd) {
    rs.num_differences = welch_diffs;
    rs.colour_segments_used = rs.welch_segments_used;
    return rs;
  }
  std::vector<const SampleSegment*> used;
  std::int64_t nd = 0;
  for (const SampleSegment& sg : segs) {
    if (sg.length() <= 4 * L + 2) continue;  // too short for the lags examined: left out
    used.push_back(&sg);
    nd += sg.length() - 1;
  }
  rs.colour_segments_used = static_cast<int>(used.size());
  rs.num_differences = nd;
  if (nd == 0) return rs;
  std::vector<double> d;
  for (int i = 0; i < g; ++i) {
    double sum = 0.0;
    for (const SampleSegment* sg : used) {
      const double* x = record.samples.data() + i;
      sum += x[(sg->end - 1) * stride] - x[sg->begin * stride];  // the sum of the segment's differences
    }
    const double mean = sum / static_cast<double>(nd);
    std::vector<double>& gam = rs.gamma_d[static_cast<size_t>(i)];
    gam.assign(static_cast<size_t>(L + 1), 0.0);
    for (const SampleSegment* sg : used) {
      const std::int64_t m = sg->length() - 1;
      d.resize(static_cast<size_t>(m));
      const double* x = record.samples.data() + i + sg->begin * stride;
      for (std::int64_t t = 0; t < m; ++t) d[static_cast<size_t>(t)] = x[(t + 1) * stride] - x[t * stride] - mean;
      for (int l = 0; l <= L; ++l) {
        double acc = 0.0;
        for (std::int64_t t = 0; t + l < m; ++t) acc += d[static_cast<size_t>(t)] * d[static_cast<size_t>(t + l)];
        gam[static_cast<size_t>(l)] += acc;
      }
    }
    for (double& v : gam) v /= static_cast<double>(nd);
  }
  return rs;
}

StatusOr<ScaleScreen> ScreenSegmentedScales(const GyroRecord& record, const std::vector<SampleSegment>& segments,
                                            const AllanCovarianceSet& set, const ScaleScreenOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (record.num_gyros() != set.num_gyros()) {
    return InvalidArgumentError("scale screen: the record and the set differ in gyros");
  }
  VGYRO_ASSIGN_OR_RETURN(const ScaleScreenRecordStats rs, ScreenSegmentedRecordStats(record, segments, options));
  return ScreenScales(rs, set, options);
}

StatusOr<ScaleScreen> ScreenScales(const GyroRecord& record, const AllanCovarianceSet& set,
                                   const ScaleScreenOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (record.num_gyros() != set.num_gyros()) {
    return InvalidArgumentError("scale screen: the record and the set differ in gyros");
  }
  VGYRO_ASSIGN_OR_RETURN(const ScaleScreenRecordStats rs, ScreenRecordStats(record, options));
  return ScreenScales(rs, set, options);
}

StatusOr<ScaleScreen> ScreenScales(const ScaleScreenRecordStats& rs, const AllanCovarianceSet& set,
                                   const ScaleScreenOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const int g = rs.num_gyros;
  if (g != set.num_gyros()) return InvalidArgumentError("scale screen: the record and the set differ in gyros");
  const size_t gs = static_cast<size_t>(std::max(g, 0));
  if (rs.psd.size() != gs || rs.psd_segments.size() != gs || rs.gamma_d.size() != gs) {
    return InvalidArgumentError("scale screen: the record statistics have the wrong number of gyros");
  }
  const bool pooled = rs.num_segments > 0;
  // Segment-pooled statistics may use a shorter Welch window (ScreenSegmentedRecordStats).
  if ((pooled ? rs.segment_length > options.segment_length : rs.segment_length != options.segment_length) ||
      rs.max_lag != options.max_lag) {
    return InvalidArgumentError("scale screen: the record statistics were computed with other options");
  }
  const double T = rs.sample_period_s, fs = 1.0 / T;
  const std::int64_t n = rs.num_rate_samples;
  const size_t K = set.num_scales();
  ScaleScreen out;
  out.excluded.assign(K, false);
  out.reasons.assign(K, "");
  const std::vector<double> sd_rel = RelativeWhiteSd(set);
  auto exclude = [&](size_t k, const std::string& why) {
    if (!out.excluded[k]) {
      out.excluded[k] = true;
      out.reasons[k] = why;
    } else if (out.reasons[k].find(why) == std::string::npos) {
      out.reasons[k] += "; " + why;
    }
  };
  auto name = [&](int i) {
    return GyroNameOr(rs.gyro_names, i);
  };

  // Spectral lines: Welch periodogram against its running median.
  const int seg = rs.segment_length;
  // Per gyro: the Welch PSD with its line bins replaced by the broadband level (empty: no PSD).
  std::vector<std::vector<double>> cleaned(static_cast<size_t>(g));
  for (int i = 0; i < g && (pooled || n >= 2 * seg); ++i) {
    const int S = rs.psd_segments[static_cast<size_t>(i)];
    const std::vector<double>& psd = rs.psd[static_cast<size_t>(i)];
    if (psd.empty() || S < 4) continue;
    const int nb = static_cast<int>(psd.size()), w = options.median_half_width;
    const int first = std::max(w, 20);  // below ~20 bins the random walk's slope defeats a running median
    cleaned[static_cast<size_t>(i)] = psd;
    const double nbins = static_cast<double>(nb - first - 1) * g;
    // Welch with a Hann window and 50 % overlap: about 1.89 S equivalent degrees of freedom per bin
    // (2 S / (1 + 2 c^2), c = 0.167 the window's overlap correlation); the false-alarm budget is spread
    // over all bins and gyros (Bonferroni).
    const double nu = 1.89 * S;
    const double thr = ChiSquareUpperQuantile(options.line_false_alarm / nbins, nu) / nu;
    const double df = fs / seg;
    std::vector<double> med(static_cast<size_t>(nb), 0.0), win;
    for (int k = first; k < nb - 1; ++k) {
      win.clear();
      for (int j = std::max(1, k - w); j <= std::min(nb - 1, k + w); ++j) {
        if (j != k) win.push_back(psd[static_cast<size_t>(j)]);
      }
      std::nth_element(win.begin(), win.begin() + static_cast<long>(win.size() / 2), win.end());
      med[static_cast<size_t>(k)] = win[win.size() / 2];
    }
    for (int k = first; k < nb - 1; ++k) {
      const double p = psd[static_cast<size_t>(k)], m0 = med[static_cast<size_t>(k)];
      if (!(m0 > 0.0) || p <= thr * m0) continue;
      // A local maximum of a run of detected bins.
      if (psd[static_cast<size_t>(k - 1)] > p || psd[static_cast<size_t>(k + 1)] > p) continue;
      SpectralLine line;
      line.gyro = i;
      line.frequency_hz = k * df;
      line.peak_ratio = p / m0;
      line.broadband_psd = m0;
      line.welch_segment_length = seg;
      for (int j = std::max(first, k - 3); j <= std::min(nb - 2, k + 3); ++j) {
        line.power_rad2_per_s2 += std::max(psd[static_cast<size_t>(j)] - m0, 0.0) * df;
      }
      out.lines.push_back(line);
      for (int j = std::max(first, k - 3); j <= std::min(nb - 2, k + 3); ++j) {
        cleaned[static_cast<size_t>(i)][static_cast<size_t>(j)] = std::min(psd[static_cast<size_t>(j)], m0);
      }
      const double a2 = 2.0 * line.power_rad2_per_s2;
      for (size_t kk = 0; kk < K; ++kk) {
        const double tau = set.tau_s(kk);
        const double av = std::max(set.ac[kk](i, i), 0.0);
        if (!(av > 0.0)) continue;
        if (ToneAvBound(a2, line.frequency_hz, tau) / av > options.bias_fraction * sd_rel[kk]) {
          std::ostringstream os;
          os.precision(4);
          os << "spectral line on " << name(i) << " at " << line.frequency_hz << " Hz (" << line.peak_ratio
             << "x the broadband level)";
          exclude(kk, os.str());
        }
      }
    }
  }
  out.excluded_by_lines = out.excluded;
  out.line_reasons = out.reasons;
  // Coloured noise: lag autocorrelations of the first differences.
  const int L = static_cast<int>(std::min<std::int64_t>(options.max_lag, std::max<std::int64_t>(n / 16, 2)));
  out.num_differences = pooled ? rs.num_differences : n - 1;
  out.num_segments = rs.num_segments;
  if (pooled) {
    out.welch_window = rs.psd_segments.empty() || rs.psd_segments[0] == 0 ? 0 : rs.segment_length;
    out.welch_segments_used = rs.welch_segments_used;
    out.colour_segments_used = rs.colour_segments_used;
  }
  // The factors of the sum below that do not depend on the gyro, once: sin(pi f T) per bin and cos(2 pi f l T)
  // per lag and bin (the same expressions in the same order as inside the sum, so the same numbers).
  std::vector<double> sines, cosines;
  size_t cos_bins = 0;
  auto cos_at = [&](int l, size_t k) { return cosines[static_cast<size_t>(l) * cos_bins + k]; };
  for (int i = 0; i < g; ++i) {
    GyroColour c;
    if (pooled ? out.num_differences > 4 * L + 1 : n > 4 * L + 2) {
      // The first differences' autocovariances (ScreenRecordStats), replaced below when a periodogram exists.
      std::vector<double> gam = rs.gamma_d[static_cast<size_t>(i)];
      gam.resize(static_cast<size_t>(L + 1));
      // With a periodogram: the autocovariance of the differences from the line-cleaned PSD instead,
      // gamma_d(l) = int 4 sin^2(pi f T) P(f) cos(2 pi f l T) df (one-sided P, lines replaced by the
      // broadband level). A line is periodic in the lag: left in, it shows up as "coloured noise" at every
      // lag (on the MIMU4444 record the common 17.5 Hz line is ~30 % of the differences' variance).
      const std::vector<double>& pc = cleaned[static_cast<size_t>(i)];
      if (!pc.empty()) {
        const double df = fs / seg;
        const size_t nb = pc.size();
        if (cos_bins != nb) {
          cos_bins = nb;
          sines.resize(nb);
          cosines.resize(static_cast<size_t>(L + 1) * nb);
          for (size_t k = 0; k < nb; ++k) {
            const double f = static_cast<double>(k) * df, sf = std::sin(M_PI * f * T);
            sines[k] = sf;
            for (int l = 0; l <= L; ++l) cosines[static_cast<size_t>(l) * nb + k] = std::cos(2.0 * M_PI * f * l * T);
          }
        }
        std::vector<double> weighted(nb);  // wk pc_k 4 sf sf, the sum's factors before the cosine, in its order
        for (size_t k = 0; k < nb; ++k) {
          const double sf = sines[k];
          const double wk = (k == 0 || k + 1 == nb) ? 0.5 : 1.0;
          weighted[k] = wk * pc[k] * 4.0 * sf * sf;
        }
        for (int l = 0; l <= L; ++l) {
          double acc = 0.0;
          for (size_t k = 0; k < nb; ++k) acc += weighted[k] * cos_at(l, k);
          gam[static_cast<size_t>(l)] = acc * df;
        }
      }
      c.gamma_d = std::move(gam);
    }
    out.colour.push_back(std::move(c));
  }
  std::vector<std::string> names(static_cast<size_t>(g));
  for (int i = 0; i < g; ++i) names[static_cast<size_t>(i)] = name(i);
  ApplyColourRule(&out, set, sd_rel, {}, options, names);

  return out;
}

StatusOr<ScaleScreen> RescreenWithTerms(const ScaleScreen& screen, const AllanCovarianceSet& set,
                                        const std::vector<ExtraNoiseTerms>& terms, const ScaleScreenOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const size_t K = set.num_scales();
  if (screen.excluded_by_lines.size() != K || screen.line_reasons.size() != K ||
      screen.colour.size() != static_cast<size_t>(set.num_gyros())) {
    return InvalidArgumentError("scale screen: the screen and the set differ in scales or gyros");
  }
  if (!terms.empty() && terms.size() != screen.colour.size()) {
    return InvalidArgumentError("scale screen: one extra-terms set per gyro is needed");
  }
  ScaleScreen out = screen;
  out.excluded = screen.excluded_by_lines;
  out.reasons = screen.line_reasons;
  std::vector<std::string> names(screen.colour.size());
  for (size_t i = 0; i < names.size(); ++i) names[i] = GyroNameOr(set.gyro_names, static_cast<int>(i));
  ApplyColourRule(&out, set, RelativeWhiteSd(set), terms, options, names);
  return out;
}

}  // namespace vgyro
