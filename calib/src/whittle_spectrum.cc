// Binned cross-periodograms of the differenced, tapered record (vgyro/calib/whittle.h).
#include <fftw3.h>
#if defined(__linux__)
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <mutex>
#include <thread>

#include "fftw_planner.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/calib/whittle_mask.h"
#include "vgyro/core/huge_pages.h"

namespace vgyro {

std::mutex& calib_internal::FftwPlannerMutex() {
  static std::mutex m;
  return m;
}

namespace {

using calib_internal::FftwPlannerMutex;

bool IsSevenSmooth(std::int64_t n) {
  for (int p : {2, 3, 5, 7}) {
    while (n % p == 0) n /= p;
  }
  return n == 1;
}

// Largest 2^a 3^b 5^c 7^d <= n (n >= 1).
std::int64_t LargestSmoothAtMost(std::int64_t n) {
  while (n > 1 && !IsSevenSmooth(n)) --n;
  return n;
}

// The FFT buffers and the spectra are fresh memory written once: AdviseHugePages (vgyro/core/huge_pages.h).
// Measured at g = 6, N = 2^20: first-touch page faults of the two 8 MB buffers and the 24 MB of spectra took
// 0.05 s and 3 x 0.03 s of the spectrum's wall time.

struct FftwBuffer {
  double* p = nullptr;
  explicit FftwBuffer(size_t n) : p(static_cast<double*>(fftw_malloc(sizeof(double) * n))) {
    if (p != nullptr) AdviseHugePages(p, sizeof(double) * n);
  }
  ~FftwBuffer() {
    if (p != nullptr) fftw_free(p);
  }
  FftwBuffer(const FftwBuffer&) = delete;
  FftwBuffer& operator=(const FftwBuffer&) = delete;
};

}  // namespace

StatusOr<QStructure> ParseQStructure(const std::string& text) {
  if (text == "full") return QStructure::kFull;
  if (text == "factor") return QStructure::kFactor;
  if (text == "auto") return QStructure::kAuto;
  return InvalidArgumentError("unknown Q structure '" + text + "' (expected full, factor or auto)");
}

const char* QStructureName(QStructure s) {
  switch (s) {
    case QStructure::kFull: return "full";
    case QStructure::kFactor: return "factor";
    case QStructure::kAuto: return "auto";
  }
  return "?";
}

Status WhittleOptions::Validate() const {
  if (!(taper_fraction >= 0.0 && taper_fraction <= 1.0)) {
    return InvalidArgumentError("whittle: taper fraction must be in [0, 1]");
  }
  if (frequency_bins < 8) return InvalidArgumentError("whittle: at least 8 frequency bins are needed");
  if (threads < 1) return InvalidArgumentError("whittle: threads must be >= 1");
  if (!(specific_floor >= 0.0) || !std::isfinite(specific_floor)) {
    return InvalidArgumentError("whittle: specific_floor must be finite and >= 0");
  }
  if (max_factor_rank < 0) return InvalidArgumentError("whittle: max_factor_rank must be >= 0");
  if (max_iterations < 1) return InvalidArgumentError("whittle: max_iterations must be >= 1");
  if (!(tolerance > 0.0)) return InvalidArgumentError("whittle: tolerance must be > 0");
  if (!(r_test_alpha > 0.0 && r_test_alpha < 1.0)) return InvalidArgumentError("whittle: r_test_alpha must be in (0, 1)");
  return OkStatus();
}

namespace {

// ComputeWhittleSpectrum; with consume (== &record.samples, which the caller no longer needs) the spectra are
// stored in the record's own storage instead of a second array of half its size: the gyros are transformed
// nthreads at a time (the first two one at a time), and after each batch the rows not yet transformed move
// towards the end of the storage (interleaved as before, a narrower stride) and the batch's spectra are written
// into the start, which the moved rows have left (gyro j's spectrum, 2K floats = K doubles, ends at (j + 1) K <=
// (j + 1) N doubles); the pages between the spectra and the moved rows are given back (ReleasePages). The same
// arithmetic on the same values in both cases: bit-identical spectra.
// rows (ComputeWhittleSpectrumFromSamples): the source is each gyro's rate samples in single precision, gyro i's
// at rows->data + i * rows->stride, and each spectrum is written over its own gyro's samples.
struct DifferenceRows {
  float* data = nullptr;
  std::int64_t stride = 0;
  std::int64_t n_rate = 0;
};

StatusOr<WhittleSpectrum> SpectrumImpl(const GyroRecord& record, const WhittleOptions& options,
                                       Eigen::MatrixXd* consume, const DifferenceRows* rows = nullptr) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (rows == nullptr) VGYRO_RETURN_IF_ERROR(record.Validate());
  const int g = record.num_gyros();
  const bool angle = record.kind == InputKind::kAngle;
  const std::int64_t n_rate =
      rows != nullptr ? rows->n_rate : static_cast<std::int64_t>(record.num_epochs()) - (angle ? 1 : 0);
  if (n_rate < 64) {
    return OutOfRangeError("whittle: the record has " + std::to_string(n_rate) +
                           " rate samples; at least 64 are needed");
  }
  const std::int64_t L = LargestSmoothAtMost(n_rate - 1);  // differenced samples used
  const std::int64_t K = (L - 1) / 2;                       // frequencies 1..K (no 0, no Nyquist)
  const double T = record.sample_period_s;

  // Tukey taper: cosine ramps over w samples at each end (h(t) = 1 between them; only the ramp is stored).
  const std::int64_t w = static_cast<std::int64_t>(std::floor(options.taper_fraction * static_cast<double>(L) / 2.0));
  std::vector<double> ramp(static_cast<size_t>(w));
  for (std::int64_t t = 0; t < w; ++t) {
    const double s = std::sin(M_PI * (static_cast<double>(t) + 0.5) / (2.0 * static_cast<double>(w)));
    ramp[static_cast<size_t>(t)] = s * s;  // 0.5 (1 - cos(pi (t + 0.5) / w)), also at L - 1 - t
  }
  const auto h = [&](std::int64_t t) {
    return t < w ? ramp[static_cast<size_t>(t)] : t >= L - w ? ramp[static_cast<size_t>(L - 1 - t)] : 1.0;
  };
  double s2 = 0.0, s4 = 0.0, d2 = h(0) * h(0) + h(L - 1) * h(L - 1);
  for (std::int64_t t = 0; t < L; ++t) {
    const double ht = h(t);
    s2 += ht * ht;
    s4 += ht * ht * ht * ht;
    if (t + 1 < L) d2 += (h(t + 1) - ht) * (h(t + 1) - ht);
  }
  // 1 - rho1 without cancellation: sum (h_{t+1} - h_t)^2 / (2 sum h^2), h = 0 outside the record.
  const double one_minus_rho1 = d2 / (2.0 * s2);
  const double rho1 = 1.0 - one_minus_rho1;
  const double norm = 1.0 / std::sqrt(s2);

  WhittleSpectrum sp;
  sp.sample_period_s = T;
  sp.num_samples = L + 1;
  sp.taper_fraction = options.taper_fraction;
  sp.variance_inflation = static_cast<double>(L) * s4 / (s2 * s2);
  sp.gyro_names = record.gyro_names;

  // Spectra: rows 2(k-1), 2(k-1)+1 = Re, Im of Z_k / sqrt(sum h^2), one column per gyro.
  const std::int64_t ne = record.num_epochs();
  Eigen::MatrixXf owned;
  float* spec_data = nullptr;
  std::int64_t spec_stride = 2 * K;  // floats from one gyro's spectrum to the next
  if (rows != nullptr) {
    spec_data = rows->data;  // gyro i's 2K floats over its own n_rate > L > 2K samples
    spec_stride = rows->stride;
  } else if (consume != nullptr) {
    spec_data = reinterpret_cast<float*>(consume->data());  // 2K g floats <= g ne doubles
  } else {
    owned.resize(2 * K, g);
    spec_data = owned.data();
    AdviseHugePages(spec_data, sizeof(float) * static_cast<std::size_t>(owned.size()));
  }
  const size_t buf_len = 2 * (static_cast<size_t>(L) / 2 + 1);
  const int nthreads = std::max(1, std::min(options.threads, g));
  // The buffers are made when first needed: consuming, the first two gyros are transformed one at a time in
  // buffer 0 (each while the record's storage is still whole but for the part already given back), so that
  // the second buffer only exists once two gyros' samples have left the storage (ReleasePages below): the
  // peak is the record, one buffer and the plan, not two buffers.
  std::vector<std::unique_ptr<FftwBuffer>> bufs(static_cast<size_t>(nthreads));
  const auto buffer = [&](int t) -> double* {
    auto& b = bufs[static_cast<size_t>(t)];
    if (b == nullptr) b = std::make_unique<FftwBuffer>(buf_len);
    return b->p;
  };
  for (int t = 0; t < (consume != nullptr || rows != nullptr ? 1 : nthreads); ++t) {
    if (buffer(t) == nullptr) return InternalError("whittle: out of memory for the FFT buffers");
  }
  // L even (the usual case): the real transform of length L as a complex one of length M = L / 2 of z_n = x_2n +
  // i x_2n+1, then split: X_k = E_k + w^k O_k, E_k = (Z_k + conj Z_{M-k}) / 2, O_k = -i (Z_k - conj Z_{M-k}) / 2,
  // w = exp(-2 pi i / L), and X_{M-k} = conj(E_k - w^k O_k), pair by pair in place. Its plan holds the twiddle
  // factors of a transform of half the length: FFTW's r2c plan of L = 3 981 312 takes 37.7 MB, the complex plan
  // of L / 2 17.6 MB (ESTIMATE, both; the r2r halfcomplex plan is smaller, 9 MB, but 9x slower). w^k comes from
  // two tables of 2048 (w^(2048 a) w^b). The spectra differ from the r2c transform's by rounding (relative 1e-16
  // typically; their single-precision values in about one in millions, docs/tool.md, issue 15 item 7).
  const bool half = L % 2 == 0;
  const std::int64_t M = L / 2;
  constexpr std::int64_t kTw = 2048;
  std::vector<double> tw_lo, tw_hi;  // cos, sin interleaved
  if (half) {
    tw_lo.resize(2 * kTw);
    tw_hi.resize(2 * static_cast<std::size_t>(M / 2 / kTw + 1));
    for (std::int64_t i = 0; i < kTw; ++i) {
      const double th = -2.0 * M_PI * static_cast<double>(i) / static_cast<double>(L);
      tw_lo[2 * i] = std::cos(th);
      tw_lo[2 * i + 1] = std::sin(th);
    }
    for (std::int64_t i = 0; 2 * i < static_cast<std::int64_t>(tw_hi.size()); ++i) {
      const double th = -2.0 * M_PI * static_cast<double>(i * kTw) / static_cast<double>(L);
      tw_hi[2 * i] = std::cos(th);
      tw_hi[2 * i + 1] = std::sin(th);
    }
  }
  fftw_plan plan;
  {
    std::lock_guard<std::mutex> lock(FftwPlannerMutex());
    auto* c = reinterpret_cast<fftw_complex*>(bufs[0]->p);
    plan = half ? fftw_plan_dft_1d(static_cast<int>(M), c, c, FFTW_FORWARD, FFTW_ESTIMATE)
                : fftw_plan_dft_r2c_1d(static_cast<int>(L), bufs[0]->p, c, FFTW_ESTIMATE);
  }
  if (plan == nullptr) return InternalError("whittle: FFTW could not make a plan of length " + std::to_string(L));
  // The gyros not yet transformed: rows [first, g) of the record, interleaved with stride `stride` from `x`
  // (in place: the rows already transformed have been squeezed out).
  const double* x = record.samples.data();
  std::int64_t stride = g;
  // Gyro i (row `row` of the current layout) into buffer tid (fill), transformed (fft).
  auto fill = [&](int tid, std::int64_t row) {
    double* in = bufs[tid]->p;
    if (rows != nullptr) {  // the single-precision samples, differenced in double (exact for two floats)
      const float* xi = rows->data + row * rows->stride;
      for (std::int64_t t = 0; t < L; ++t) {
        in[t] = h(t) * (static_cast<double>(xi[t + 1]) - static_cast<double>(xi[t]));
      }
      return;
    }
    const double* xi = x + row;
    if (!angle) {
      for (std::int64_t t = 0; t < L; ++t) in[t] = h(t) * (xi[(t + 1) * stride] - xi[t * stride]);
    } else {
      // rate_t = (theta_{t+1} - theta_t) / T; z_t = rate_{t+1} - rate_t.
      for (std::int64_t t = 0; t < L; ++t) {
        in[t] = h(t) * ((xi[(t + 2) * stride] - xi[(t + 1) * stride]) - (xi[(t + 1) * stride] - xi[t * stride])) / T;
      }
    }
  };
  // The split of the half-length transform (z: re, im interleaved), X_1 .. X_{M-1} in place of Z_1 .. Z_{M-1}.
  auto split = [&](double* z) {
    for (std::int64_t k = 1; 2 * k <= M; ++k) {
      const std::int64_t m = M - k;
      const double ar = z[2 * k], ai = z[2 * k + 1], br = z[2 * m], bi = z[2 * m + 1];
      if (m == k) {  // X_{M/2} = conj Z_{M/2}
        z[2 * k + 1] = -ai;
        continue;
      }
      const double* hi = &tw_hi[static_cast<std::size_t>(2 * (k / kTw))];
      const double* lo = &tw_lo[static_cast<std::size_t>(2 * (k % kTw))];
      const double wr = hi[0] * lo[0] - hi[1] * lo[1], wi = hi[0] * lo[1] + hi[1] * lo[0];
      const double er = 0.5 * (ar + br), ei = 0.5 * (ai - bi);  // E = (Z_k + conj Z_m) / 2
      const double or_ = 0.5 * (ai + bi), oi = -0.5 * (ar - br);  // O = -i (Z_k - conj Z_m) / 2
      const double pr = wr * or_ - wi * oi, pi = wr * oi + wi * or_;  // w O
      z[2 * k] = er + pr;
      z[2 * k + 1] = ei + pi;
      z[2 * m] = er - pr;
      z[2 * m + 1] = -(ei - pi);
    }
  };
  auto fft = [&](int tid) {
    double* in = bufs[tid]->p;
    if (half) {
      fftw_execute_dft(plan, reinterpret_cast<fftw_complex*>(in), reinterpret_cast<fftw_complex*>(in));
      split(in);
    } else {
      fftw_execute_dft_r2c(plan, in, reinterpret_cast<fftw_complex*>(in));
    }
  };
  auto transform = [&](int tid, std::int64_t row) {
    fill(tid, row);
    fft(tid);
  };
  auto store = [&](int tid, int i) {
    const double* in = bufs[tid]->p;
    float* col = spec_data + static_cast<std::int64_t>(i) * spec_stride;
    for (std::int64_t k = 1; k <= K; ++k) {
      col[2 * (k - 1)] = static_cast<float>(in[2 * k] * norm);
      col[2 * (k - 1) + 1] = static_cast<float>(in[2 * k + 1] * norm);
    }
  };
  // Consuming: rows [first + b, g) from stride g - first at x to stride g - first - b ending at the storage's
  // end, backwards (every destination is at or after its source, and after every source still to be read).
  auto move_rows = [&](int first, int b) {
    double* base = consume->data();
    const std::int64_t r = g - first, keep = r - b;
    double* dst = base + static_cast<std::int64_t>(first + b) * ne;
    const double* src = x;
    for (std::int64_t k = ne - 1; k >= 0 && keep > 0; --k) {
      for (std::int64_t q = keep - 1; q >= 0; --q) dst[k * keep + q] = src[k * r + b + q];
    }
    x = dst;
    stride = keep;
  };
  if (rows != nullptr) {
    // Each gyro on its own: its differences into a buffer, transformed, and its spectrum written over its samples.
    std::vector<std::thread> th;
    std::vector<Status> st(static_cast<size_t>(nthreads));
    for (int t = 0; t < nthreads; ++t) {
      auto work = [&, t] {
        if (buffer(t) == nullptr) {
          st[static_cast<size_t>(t)] = InternalError("whittle: out of memory for the FFT buffers");
          return;
        }
        for (int i = t; i < g; i += nthreads) {
          transform(t, i);
          store(t, i);
        }
      };
      if (t + 1 < nthreads) {
        th.emplace_back(work);
      } else {
        work();
      }
    }
    for (auto& t : th) t.join();
    for (const Status& e : st) VGYRO_RETURN_IF_ERROR(e);
  }
  for (int first = 0; rows == nullptr && first < g;) {
    const int b = consume != nullptr && first < 2 ? 1 : std::min(nthreads, g - first);
    for (int t = 0; t < b; ++t) {
      if (buffer(t) == nullptr) return InternalError("whittle: out of memory for the FFT buffers");
    }
    const std::int64_t row0 = consume != nullptr ? 0 : first;
    if (b == 1 && consume != nullptr && nthreads > 1 && first + 1 < g) {
      // One gyro: its samples are in the buffer once filled, so the other rows move while it is transformed.
      fill(0, row0);
      std::thread th(fft, 0);
      move_rows(first, b);
      th.join();
    } else {
      {
        std::vector<std::thread> th;
        for (int t = 1; t < b; ++t) th.emplace_back(transform, t, row0 + t);
        transform(0, row0);
        for (auto& t : th) t.join();
      }
      if (consume != nullptr) move_rows(first, b);
    }
    if (consume != nullptr) {
      // Between the spectra so far and the rows still to be transformed (which have just left the batch's
      // rows): given back before the batch's spectra are written (into fresh pages at its start).
      double* base = consume->data();
      ReleasePages(base + static_cast<std::int64_t>(first) * K,
                   sizeof(double) * static_cast<std::size_t>(static_cast<std::int64_t>(first + b) * ne -
                                                             static_cast<std::int64_t>(first) * K));
    }
    for (int t = 0; t < b; ++t) store(t, first + t);
    first += b;
  }
  {
    std::lock_guard<std::mutex> lock(FftwPlannerMutex());
    fftw_destroy_plan(plan);
  }
  bufs.clear();
  const Eigen::Map<const Eigen::MatrixXf, 0, Eigen::OuterStride<>> spec(spec_data, 2 * K, g,
                                                                       Eigen::OuterStride<>(spec_stride));

  // Log-spaced bin edges over k = 1..K: [e_j, e_{j+1}).
  std::vector<std::int64_t> edges{1};
  const double lk = std::log(static_cast<double>(K) + 1.0);
  for (int j = 1; j <= options.frequency_bins; ++j) {
    const auto e = static_cast<std::int64_t>(std::llround(std::exp(lk * j / options.frequency_bins)));
    if (e > edges.back()) edges.push_back(std::min<std::int64_t>(e, K + 1));
  }
  if (edges.back() != K + 1) edges.push_back(K + 1);
  const int nb = static_cast<int>(edges.size()) - 1;
  sp.count.assign(nb, 0.0);
  sp.a.assign(nb, 0.0);
  sp.omega.assign(nb, 0.0);
  sp.periodogram.assign(nb, Eigen::MatrixXd::Zero(g, g));
  for (int b = 0; b < nb; ++b) {
    double sa = 0.0, so = 0.0;
    for (std::int64_t k = edges[b]; k < edges[b + 1]; ++k) {
      const double sk = std::sin(M_PI * static_cast<double>(k) / static_cast<double>(L));  // sin(w/2)
      sa += 2.0 * one_minus_rho1 + 4.0 * rho1 * sk * sk;
      so += 2.0 * M_PI * static_cast<double>(k) / static_cast<double>(L);
    }
    const double n = static_cast<double>(edges[b + 1] - edges[b]);
    sp.count[b] = n;
    sp.a[b] = sa / n;
    sp.omega[b] = so / n;
  }
  sp.num_frequencies = K;
  // Cross-periodograms: sums of Re(Z_i conj Z_j) = Re_i Re_j + Im_i Im_j, in chunks of at most 4096
  // frequencies (single-precision products, double accumulation), bins split between the threads.
  auto cross = [&](int b0, int b1) {
    constexpr std::int64_t kChunk = 4096;
    for (int b = b0; b < b1; ++b) {
      Eigen::MatrixXd acc = Eigen::MatrixXd::Zero(g, g);
      for (std::int64_t k0 = edges[b]; k0 < edges[b + 1]; k0 += kChunk) {
        const std::int64_t k1 = std::min(edges[b + 1], k0 + kChunk);
        const auto blk = spec.middleRows(2 * (k0 - 1), 2 * (k1 - k0));
        Eigen::MatrixXf p = blk.transpose() * blk;
        acc += p.cast<double>();
      }
      sp.periodogram[b] = acc / sp.count[b];
    }
  };
  {
    // Split so that each thread gets about half of the frequencies.
    int split = nb;
    if (nthreads > 1) {
      std::int64_t half = K / 2, seen = 0;
      for (int b = 0; b < nb; ++b) {
        seen += edges[b + 1] - edges[b];
        if (seen >= half) {
          split = b + 1;
          break;
        }
      }
      std::thread t1(cross, split, nb);
      cross(0, split);
      t1.join();
    } else {
      cross(0, nb);
    }
  }
  return sp;
}

}  // namespace

StatusOr<WhittleSpectrum> ComputeWhittleSpectrum(const GyroRecord& record, const WhittleOptions& options) {
  return SpectrumImpl(record, options, nullptr);
}

StatusOr<WhittleSpectrum> ComputeSegmentedWhittleSpectrum(const GyroRecord& rate_record,
                                                          const std::vector<SampleSegment>& segments,
                                                          const WhittleOptions& options,
                                                          std::int64_t* left_out_epochs) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  VGYRO_RETURN_IF_ERROR(rate_record.Validate());
  if (rate_record.kind != InputKind::kRate) return InvalidArgumentError("whittle: segments of a rate record are needed");
  const int g = rate_record.num_gyros();
  const double T = rate_record.sample_period_s;
  std::int64_t prev_end = 0;
  struct Bin {
    double low_hz, high_hz, count, a, omega;
    Eigen::MatrixXd periodogram;
  };
  std::vector<Bin> bins;
  WhittleSpectrum out;
  out.sample_period_s = T;
  out.taper_fraction = options.taper_fraction;
  out.gyro_names = rate_record.gyro_names;
  double inflation_sum = 0.0;
  for (const SampleSegment& s : segments) {
    if (s.begin < prev_end || s.end <= s.begin || s.end > rate_record.num_epochs()) {
      return InvalidArgumentError("whittle: segments must be disjoint, increasing and inside the record");
    }
    prev_end = s.end;
    if (s.length() < 64) {
      if (left_out_epochs != nullptr) *left_out_epochs += s.length();
      continue;
    }
    GyroRecord piece;  // one segment at a time
    piece.sample_period_s = T;
    piece.kind = InputKind::kRate;
    piece.gyro_names = rate_record.gyro_names;
    piece.samples = rate_record.samples.middleCols(s.begin, s.length());
    VGYRO_ASSIGN_OR_RETURN(const WhittleSpectrum sp, ComputeWhittleSpectrum(piece, options));
    std::vector<double> lo, hi;
    WhittleBinFrequencies(sp, &lo, &hi);
    for (size_t b = 0; b < sp.count.size(); ++b) {
      bins.push_back({lo[b], hi[b], sp.count[b], sp.a[b], sp.omega[b], sp.periodogram[b]});
    }
    out.num_samples += sp.num_samples;
    out.num_frequencies += sp.num_frequencies;
    inflation_sum += sp.variance_inflation * static_cast<double>(sp.num_frequencies);
    const std::int64_t L = sp.num_samples - 1;
    out.shortest_transform_length =
        out.shortest_transform_length == 0 ? L : std::min(out.shortest_transform_length, L);
    ++out.num_segments;
  }
  if (out.num_segments == 0) {
    return OutOfRangeError("whittle: no segment has the 64 rate samples a spectrum needs");
  }
  // The taper's variance inflation differs by segment only through its length (rounding of the ramp): the mean
  // over the Fourier frequencies.
  out.variance_inflation = inflation_sum / static_cast<double>(out.num_frequencies);
  std::stable_sort(bins.begin(), bins.end(), [](const Bin& x, const Bin& y) { return x.omega < y.omega; });
  for (Bin& b : bins) {
    out.low_hz.push_back(b.low_hz);
    out.high_hz.push_back(b.high_hz);
    out.count.push_back(b.count);
    out.a.push_back(b.a);
    out.omega.push_back(b.omega);
    out.periodogram.push_back(std::move(b.periodogram));
  }
  (void)g;
  return out;
}

StatusOr<WhittleSpectrum> ComputeWhittleSpectrumFromSamples(float* rows, std::int64_t row_stride,
                                                            std::int64_t n_rate, double sample_period_s,
                                                            const std::vector<std::string>& gyro_names,
                                                            const WhittleOptions& options) {
  if (rows == nullptr || gyro_names.empty()) return InvalidArgumentError("whittle: no samples");
  if (row_stride < n_rate) return InvalidArgumentError("whittle: row stride below the record's length");
  if (!(sample_period_s > 0.0) || !std::isfinite(sample_period_s)) {
    return InvalidArgumentError("whittle: sample period must be finite and > 0");
  }
  GyroRecord names_only;  // the names, the period and the kind; the samples come from rows
  names_only.gyro_names = gyro_names;
  names_only.sample_period_s = sample_period_s;
  names_only.kind = InputKind::kRate;
  names_only.samples.resize(static_cast<Eigen::Index>(gyro_names.size()), 0);
  const DifferenceRows src{rows, row_stride, n_rate};
  return SpectrumImpl(names_only, options, nullptr, &src);
}

StatusOr<WhittleSpectrum> ComputeWhittleSpectrumConsuming(GyroRecord* record, const WhittleOptions& options) {
  if (record == nullptr) return InvalidArgumentError("whittle: no record");
  StatusOr<WhittleSpectrum> out = SpectrumImpl(*record, options, &record->samples);
  record->samples = Eigen::MatrixXd();  // released on every path
  record->time_s = Eigen::VectorXd();
  return out;
}

}  // namespace vgyro
