// WhittleRecordStream (vgyro/calib/whittle_stream.h).
#include "vgyro/calib/whittle_stream.h"

#include <sys/mman.h>

#include <algorithm>
#include <sstream>
#include <utility>

#include "calibrate_internal.h"
#include "vgyro/allan/allan.h"
#include "vgyro/calib/scale_screen.h"
#include "vgyro/calib/whittle.h"

namespace vgyro {

struct WhittleRecordStream::Impl {
  std::vector<std::string> names;
  double T = 0.0;
  std::int64_t capacity = 0;
  CalibrationOptions options;
  NonOverlappingOctaveAccumulator octaves;
  std::unique_ptr<ScreenStatsAccumulator> screen;  // with the frequency mask only
  float* rows = nullptr;                           // gyro i's samples (less offset(i)) at rows + i * capacity
  std::size_t bytes = 0;
  std::int64_t epochs = 0;
  Eigen::VectorXd offset;  // the first epoch, subtracted from every sample before rounding
  bool finished = false;

  Impl(std::vector<std::string> n, double t, std::int64_t cap, const CalibrationOptions& o)
      : names(std::move(n)), T(t), capacity(cap), options(o), octaves(static_cast<int>(names.size()), t) {}
  ~Impl() { Release(); }
  void Release() {
    if (rows != nullptr) munmap(rows, bytes);
    rows = nullptr;
  }
};

WhittleRecordStream::WhittleRecordStream() = default;
WhittleRecordStream::~WhittleRecordStream() = default;

StatusOr<std::unique_ptr<WhittleRecordStream>> WhittleRecordStream::Create(std::vector<std::string> gyro_names,
                                                                          double sample_period_s,
                                                                          std::int64_t capacity_epochs,
                                                                          const CalibrationOptions& options) {
  if (options.method != CalibrationMethod::kWhittle) {
    return InvalidArgumentError("whittle stream: CalibrationOptions::method must be whittle");
  }
  VGYRO_RETURN_IF_ERROR(options.whittle.Validate());
  if (gyro_names.empty()) return InvalidArgumentError("whittle stream: no gyros");
  if (!(sample_period_s > 0.0) || !std::isfinite(sample_period_s)) {
    return InvalidArgumentError("whittle stream: sample period must be finite and > 0");
  }
  if (capacity_epochs < 2) return InvalidArgumentError("whittle stream: capacity_epochs must be >= 2");
  const int g = static_cast<int>(gyro_names.size());
  std::unique_ptr<WhittleRecordStream> s(new WhittleRecordStream());
  s->impl_ = std::make_unique<Impl>(std::move(gyro_names), sample_period_s, capacity_epochs, options);
  Impl& m = *s->impl_;
  if (options.whittle.mask.enabled) {
    VGYRO_ASSIGN_OR_RETURN(m.screen, ScreenStatsAccumulator::Create(m.names, sample_period_s, options.screen));
  }
  m.bytes = sizeof(float) * static_cast<std::size_t>(g) * static_cast<std::size_t>(capacity_epochs);
  void* p = mmap(nullptr, m.bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  if (p == MAP_FAILED) {
    return OutOfRangeError("whittle stream: could not reserve " + std::to_string(m.bytes >> 20) +
                           " MiB of address space for the samples");
  }
  m.rows = static_cast<float*>(p);
  return s;
}

std::int64_t WhittleRecordStream::num_epochs() const { return impl_->epochs; }

Status WhittleRecordStream::Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk) {
  Impl& m = *impl_;
  const int g = static_cast<int>(m.names.size());
  if (m.finished) return FailedPreconditionError("whittle stream: Push after Finish");
  if (chunk.rows() != g) {
    return InvalidArgumentError("whittle stream: a chunk of " + std::to_string(chunk.rows()) + " rows for " +
                                std::to_string(g) + " gyros");
  }
  const Eigen::Index n = chunk.cols();
  if (n == 0) return OkStatus();
  if (m.epochs + n > m.capacity) {
    return OutOfRangeError("whittle stream: more than the " + std::to_string(m.capacity) + " epochs reserved");
  }
  // The octave accumulator first: it checks every sample (and keeps its state on an error).
  VGYRO_RETURN_IF_ERROR(m.octaves.Push(chunk));
  if (m.screen != nullptr) VGYRO_RETURN_IF_ERROR(m.screen->Push(chunk));
  // x_t - x_0, rounded once to single precision; gyro-major.
  if (m.epochs == 0) m.offset = chunk.col(0);
  for (int i = 0; i < g; ++i) {
    float* xi = m.rows + static_cast<std::int64_t>(i) * m.capacity + m.epochs;
    const double c = m.offset(i);
    for (Eigen::Index k = 0; k < n; ++k) xi[k] = static_cast<float>(chunk(i, k) - c);
  }
  m.epochs += n;
  return OkStatus();
}

StatusOr<CalibrationResult> WhittleRecordStream::Finish() {
  Impl& m = *impl_;
  if (m.finished) return FailedPreconditionError("whittle stream: Finish twice");
  m.finished = true;
  struct ReleaseOnReturn {
    Impl* m;
    ~ReleaseOnReturn() { m->Release(); }
  } release{&m};
  const int g = static_cast<int>(m.names.size());
  const CalibrationOptions& options = m.options;
  const std::int64_t n = m.epochs;
  if (options.progress) {
    std::ostringstream os;
    os << "whittle spectrum: " << g << " gyros, " << n << " epochs, taper " << options.whittle.taper_fraction
       << ", " << options.whittle.frequency_bins << " bins (record streamed: single-precision samples)";
    options.progress(os.str());
  }
  CalibrationResult out;
  {
    // CalibrateRecord's set: the variances only (diagonal_only, off-diagonals 0).
    auto scales = MakeScales("octave", n, AllanEstimator::kNonOverlapping);
    StatusOr<AllanCovarianceSet> set = scales.ok() && !scales->empty()
                                           ? m.octaves.Finish(*scales)
                                           : StatusOr<AllanCovarianceSet>(OutOfRangeError("no octave scale"));
    if (set.ok()) {
      for (auto& ac : set->ac) ac = Eigen::MatrixXd(ac.diagonal().asDiagonal());
      set->diagonal_only = true;
      set->gyro_names = m.names;
    }
    calib_internal::SetWhittleAllan(std::move(set), n, m.T, m.names, &out);
  }
  std::future<calib_internal::KernelMatrices> kernels = calib_internal::LaunchAdequacyKernels(out.acov);
  std::vector<std::string> screen_notes;
  if (m.screen != nullptr) {
    StatusOr<ScaleScreenRecordStats> rs = m.screen->Finish();
    if (!rs.ok() && rs.status().code() == StatusCode::kFailedPrecondition) return rs.status();
    m.screen.reset();
    if (options.progress) {
      options.progress("line and colour screen (Welch periodogram of each gyro) for the frequency mask");
    }
    calib_internal::SetWhittleScreen(rs, options, &out, &screen_notes);
  }
  VGYRO_ASSIGN_OR_RETURN(WhittleSpectrum sp, ComputeWhittleSpectrumFromSamples(m.rows, m.capacity, n, m.T, m.names,
                                                                                   options.whittle));
  m.Release();
  return calib_internal::CalibrateWhittleSpectrum(std::move(out), std::move(screen_notes), std::move(kernels),
                                                  std::move(sp), m.names, m.T, options);
}

}  // namespace vgyro
