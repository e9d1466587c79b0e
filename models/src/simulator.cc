#include "vgyro/models/simulator.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

std::uint64_t SplitMix64(std::uint64_t* x) {
  std::uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

inline std::uint64_t Rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

StatusOr<double> ParseNumber(const std::string& s, const std::string& spec) {
  try {
    size_t used = 0;
    const double v = std::stod(s, &used);
    if (used != s.size() || !std::isfinite(v)) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    return InvalidArgumentError("rate profile '" + spec + "': '" + s + "' is not a finite number");
  }
}

}  // namespace

double RateProfile::RateAt(double t) const {
  switch (kind) {
    case Kind::kZero: return 0.0;
    case Kind::kConstant: return value_rad_s;
    case Kind::kSinusoid: return amplitude_rad_s * std::sin(2.0 * 3.14159265358979323846 * frequency_hz * t);
    case Kind::kSteps: return (static_cast<std::int64_t>(std::floor(t / period_s)) % 2 != 0) ? value_rad_s : 0.0;
  }
  return 0.0;
}

StatusOr<RateProfile> RateProfile::Parse(const std::string& spec) {
  std::vector<std::string> parts;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ':')) parts.push_back(item);
  RateProfile p;
  if (spec == "zero" || spec.empty()) return p;
  if (parts.size() == 2 && parts[0] == "const") {
    p.kind = Kind::kConstant;
    VGYRO_ASSIGN_OR_RETURN(p.value_rad_s, ParseNumber(parts[1], spec));
    return p;
  }
  if (parts.size() == 3 && parts[0] == "sin") {
    p.kind = Kind::kSinusoid;
    VGYRO_ASSIGN_OR_RETURN(p.amplitude_rad_s, ParseNumber(parts[1], spec));
    VGYRO_ASSIGN_OR_RETURN(p.frequency_hz, ParseNumber(parts[2], spec));
    return p;
  }
  if (parts.size() == 3 && parts[0] == "steps") {
    p.kind = Kind::kSteps;
    VGYRO_ASSIGN_OR_RETURN(p.value_rad_s, ParseNumber(parts[1], spec));
    VGYRO_ASSIGN_OR_RETURN(p.period_s, ParseNumber(parts[2], spec));
    if (!(p.period_s > 0)) return InvalidArgumentError("rate profile '" + spec + "': step period must be > 0");
    return p;
  }
  return InvalidArgumentError("unknown rate profile '" + spec +
                              "' (expected zero, const:W, sin:AMP:FREQ_HZ or steps:SIZE:PERIOD_S; rad/s, Hz, s)");
}

Status SimulatorOptions::Validate() const {
  for (const auto& t : extra_terms) {
    if (!(t.quantization_rad >= 0) || !(t.bias_instability_rad_s >= 0) || !(t.gauss_markov_sigma_rad_s >= 0) ||
        !(t.gauss_markov_tau_s >= 0) || !(t.rate_ramp_rad_s2 >= 0) || !std::isfinite(t.rate_ramp_rad_s2) ||
        !std::isfinite(t.quantization_rad) || !std::isfinite(t.bias_instability_rad_s) ||
        !std::isfinite(t.gauss_markov_sigma_rad_s) || !std::isfinite(t.gauss_markov_tau_s)) {
      return InvalidArgumentError("extra noise terms must be finite and >= 0");
    }
    if (t.gauss_markov_sigma_rad_s > 0 && !(t.gauss_markov_tau_s > 0)) {
      return InvalidArgumentError("a Gauss-Markov term needs a correlation time > 0");
    }
  }
  return OkStatus();
}

NormalRng::NormalRng(std::uint64_t seed) {
  std::uint64_t x = seed;
  for (auto& w : s_) w = SplitMix64(&x);
}

std::uint64_t NormalRng::NextU64() {
  const std::uint64_t result = Rotl(s_[0] + s_[3], 23) + s_[0];
  const std::uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = Rotl(s_[3], 45);
  return result;
}

double NormalRng::Uniform() { return static_cast<double>(static_cast<std::int64_t>(NextU64() >> 11)) * 0x1.0p-53; }

namespace {

// Ziggurat tables for the half-normal density f(x) = exp(-x^2/2) (Marsaglia & Tsang, J. Stat. Softw.
// 5(8), 2000), with 256 layers of equal area V. Layout (written here from the construction, not copied):
//   x[0] = V / f(r)   virtual width of the base layer (rectangle [0, r] x [0, f(r)] plus the tail x > r)
//   x[1] = r = 3.6541528853610088, the start of the tail
//   x[i+1] = f^-1(f(x[i]) + V / x[i]), so that layer i (i >= 1), the box [0, x[i]] x [f(x[i]), f(x[i+1])],
//            has area V; x[256] = 0 and f(x[256]) = 1 close the top layer.
//   V = r f(r) + integral_r^inf f = 4.92867323399e-3 makes the recursion end at height 1.
// Sampling layer i: x = U x[i]; x < x[i+1] lies under the curve (accept, about 99 % of draws); otherwise
// i = 0 draws from the tail (Marsaglia's exponential rejection) and i >= 1 accepts the wedge point when a
// uniform height in [f(x[i]), f(x[i+1])] falls below f(x). Every branch is an exact rejection step, so the
// result is exactly N(0, 1) up to the 53-bit resolution of U.
struct ZigguratTables {
  static constexpr int kLayers = 256;
  static constexpr double kR = 3.6541528853610088;
  static constexpr double kV = 4.92867323399e-3;
  double x[kLayers + 1];
  double f[kLayers + 1];
  ZigguratTables() {
    const auto fn = [](double v) { return std::exp(-0.5 * v * v); };
    x[0] = kV / fn(kR);
    x[1] = kR;
    f[0] = 0.0;  // unused: the base layer's wedge is the tail
    f[1] = fn(kR);
    for (int i = 1; i < kLayers - 1; ++i) {
      x[i + 1] = std::sqrt(-2.0 * std::log(kV / x[i] + f[i]));
      f[i + 1] = fn(x[i + 1]);
    }
    x[kLayers] = 0.0;
    f[kLayers] = 1.0;
  }
};

const ZigguratTables& Ziggurat() {
  static const ZigguratTables tables;  // immutable after construction (thread-safe static init)
  return tables;
}

// The 53 high bits as a double in [0, 1): through int64 (exact below 2^53), which is one instruction,
// where an unsigned 64-bit conversion is a branchy sequence on x86-64.
inline double HighBitsToUnit(std::uint64_t bits) {
  return static_cast<double>(static_cast<std::int64_t>(bits >> 11)) * 0x1.0p-53;
}

// Bit 8 of the draw as a sign factor, without a branch (it is unpredictable by design).
inline double SignFactor(std::uint64_t bits) { return 1.0 - 2.0 * static_cast<double>((bits >> 8) & 1u); }

}  // namespace

double NormalRng::NormalSlow(std::uint64_t bits) {
  const ZigguratTables& z = Ziggurat();
  while (true) {
    const int i = static_cast<int>(bits & 0xff);
    const double sign = SignFactor(bits);
    const double x = HighBitsToUnit(bits) * z.x[i];
    if (x < z.x[i + 1]) return sign * x;
    if (i == 0) {  // tail beyond r: a = -ln(U1)/r, accept when -2 ln(U2) > a^2; returns r + a
      double a, b;
      do {
        a = -std::log(HighBitsToUnit(NextU64()) + 0x1.0p-54) / ZigguratTables::kR;
        b = -std::log(HighBitsToUnit(NextU64()) + 0x1.0p-54);
      } while (2.0 * b < a * a);
      return sign * (ZigguratTables::kR + a);
    }
    const double y = z.f[i] + Uniform() * (z.f[i + 1] - z.f[i]);
    if (y < std::exp(-0.5 * x * x)) return sign * x;
    bits = NextU64();
  }
}

double NormalRng::Normal() {
  const ZigguratTables& z = Ziggurat();
  const std::uint64_t bits = NextU64();
  const int i = static_cast<int>(bits & 0xff);
  const double x = HighBitsToUnit(bits) * z.x[i];
  if (x < z.x[i + 1]) return SignFactor(bits) * x;
  return NormalSlow(bits);
}

void NormalRng::FillNormal(double* out, Eigen::Index n) {
  const ZigguratTables& z = Ziggurat();
  const double* zx = z.x;
  for (Eigen::Index k = 0; k < n; ++k) {
    const std::uint64_t bits = NextU64();
    const int i = static_cast<int>(bits & 0xff);
    const double x = HighBitsToUnit(bits) * zx[i];
    if (x < zx[i + 1]) {
      out[k] = SignFactor(bits) * x;
    } else {
      out[k] = NormalSlow(bits);
    }
  }
}

Eigen::MatrixXd PsdSquareRoot(const Eigen::MatrixXd& M) {
  Eigen::LLT<Eigen::MatrixXd> llt(M);
  if (llt.info() == Eigen::Success) return llt.matrixL();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(M);
  const Eigen::VectorXd d = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return es.eigenvectors() * d.asDiagonal();
}

StatusOr<ArraySimulator> ArraySimulator::Create(const ArrayNoiseModel& model, const SimulatorOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (model.num_gyros() == 0) return FailedPreconditionError("model has no gyros");
  if (!model.is_psd()) return FailedPreconditionError("cannot simulate a model that is not positive semidefinite");
  if (!options.extra_terms.empty() && static_cast<int>(options.extra_terms.size()) != model.num_gyros()) {
    return InvalidArgumentError("extra_terms has " + std::to_string(options.extra_terms.size()) + " entries for " +
                                std::to_string(model.num_gyros()) + " gyros");
  }
  return ArraySimulator(model, options);
}

ArraySimulator::ArraySimulator(const ArrayNoiseModel& model, const SimulatorOptions& options)
    : g_(model.num_gyros()), T_(model.sample_period_s()), options_(options), rng_(options.seed) {
  // White part: v_k ~ N(0, R_d); for interval averaging it also carries the random walk's within-interval
  // part e_k ~ N(0, Q_d/12): the mean of a Brownian motion over [0, T] minus the mean of its end points has
  // variance Q T (1/3 - 1/4) = Q_d/12 and is uncorrelated with the increment, hence independent (Gaussian).
  const Eigen::MatrixXd white = options.sampling == RandomWalkSampling::kIntervalAverage
                                    ? Eigen::MatrixXd(model.R_per_sample() + model.Q_per_sample() / 12.0)
                                    : model.R_per_sample();
  l_w_ = PsdSquareRoot(white);
  l_q_ = PsdSquareRoot(model.Q_per_sample());
  bias_ = Eigen::VectorXd::Zero(g_);
  terms_ = options.extra_terms.empty() ? model.extra_terms() : options.extra_terms;
  if (terms_.empty()) terms_.assign(static_cast<size_t>(g_), ExtraNoiseTerms{});
  quant_prev_ = Eigen::VectorXd::Zero(g_);
  // Flicker (bias instability) as a bank of Gauss-Markov poles, time constants 4^j T (j = 0..11),
  // equal variances scaled so that the Allan variance at mid-band equals 2 ln2 B^2 / pi (the bank of
  // BiasInstabilityAllanShape in theory.h, which the fit's kernel uses).
  const int poles = kFlickerRelaxations;
  flicker_phi_.resize(poles);
  flicker_gain_.resize(poles);
  const double flicker_var_per_pole = 2.0 * std::log(2.0) / 3.14159265358979323846 * FlickerRelaxationVariance();
  for (int j = 0; j < poles; ++j) {
    const double tc = T_ * std::pow(4.0, j);
    flicker_phi_(j) = std::exp(-T_ / tc);
    flicker_gain_(j) = std::sqrt(flicker_var_per_pole * (1.0 - flicker_phi_(j) * flicker_phi_(j)));
  }
  gm_state_ = Eigen::MatrixXd::Zero(g_, 1 + poles);
  // Start the stationary processes in their stationary distribution.
  for (int i = 0; i < g_; ++i) {
    const auto& t = terms_[static_cast<size_t>(i)];
    if (t.gauss_markov_sigma_rad_s > 0) gm_state_(i, 0) = t.gauss_markov_sigma_rad_s * rng_.Normal();
    if (t.bias_instability_rad_s > 0) {
      for (int j = 0; j < poles; ++j) {
        gm_state_(i, 1 + j) = std::sqrt(flicker_var_per_pole) * t.bias_instability_rad_s * rng_.Normal();
      }
    }
    if (t.quantization_rad > 0) quant_prev_(i) = t.quantization_rad * rng_.Normal();
  }
}

void ArraySimulator::Generate(Eigen::Ref<Eigen::MatrixXd> out, Eigen::VectorXd* true_rate) {
  VGYRO_DCHECK(out.rows() == g_);
  const Eigen::Index n = out.cols();
  const bool average = options_.sampling == RandomWalkSampling::kIntervalAverage;
  // Per epoch 2g normals, contiguous (z_ is column-major 2g x n), so the stream does not depend on the
  // chunk sizes: rows 0..g-1 drive the white part, rows g..2g-1 the random-walk increment u_k.
  // Work in blocks that stay in cache (the normals of a 65536-epoch chunk would be 6 MB for g = 6).
  const Eigen::Index block = std::max<Eigen::Index>(1, 16384 / std::max(1, g_));
  z_.resize(2 * g_, std::min(block, n));
  u_.resize(g_, z_.cols());
  // Interval average: y_k = b_k + u_k / 2 + e_k + v_k, where e_k (the Brownian bridge's mean over the
  // interval, Cov Q_d/12) is independent of u_k, so e_k + v_k is drawn at once through l_w_ (see the
  // constructor). Point sampling: y_k = b_k + v_k.
  const double half = average ? 0.5 : 0.0;
  double* b = bias_.data();
  for (Eigen::Index k0 = 0; k0 < n; k0 += block) {
    const Eigen::Index nb = std::min(block, n - k0);
    auto z = z_.leftCols(nb);
    rng_.FillNormal(z.data(), z.size());
    auto y = out.middleCols(k0, nb);
    y.noalias() = l_w_ * z.topRows(g_);
    auto uu = u_.leftCols(nb);
    uu.noalias() = l_q_ * z.bottomRows(g_);
    const double* u = uu.data();
    for (Eigen::Index k = 0; k < nb; ++k) {
      double* yk = &y(0, k);
      const double* uk = u + k * g_;
      for (int i = 0; i < g_; ++i) {
        yk[i] += b[i] + half * uk[i];
        b[i] += uk[i];
      }
    }
  }
  bool any_extra = false;
  for (const auto& t : terms_) any_extra = any_extra || t.any();
  if (any_extra) {
    for (Eigen::Index k = 0; k < n; ++k) {
      for (int i = 0; i < g_; ++i) {
        const auto& t = terms_[static_cast<size_t>(i)];
        if (t.quantization_rad > 0) {  // white angle noise -> differenced rate noise
          const double q = t.quantization_rad * rng_.Normal();
          out(i, k) += (q - quant_prev_(i)) / T_;
          quant_prev_(i) = q;
        }
        if (t.gauss_markov_sigma_rad_s > 0) {
          const double phi = std::exp(-T_ / t.gauss_markov_tau_s);
          gm_state_(i, 0) = phi * gm_state_(i, 0) + t.gauss_markov_sigma_rad_s * std::sqrt(1 - phi * phi) * rng_.Normal();
          out(i, k) += gm_state_(i, 0);
        }
        if (t.rate_ramp_rad_s2 > 0) out(i, k) += t.rate_ramp_rad_s2 * static_cast<double>(k_ + k) * T_;
        if (t.bias_instability_rad_s > 0) {
          for (Eigen::Index j = 0; j < flicker_phi_.size(); ++j) {
            double& s = gm_state_(i, 1 + j);
            s = flicker_phi_(j) * s + t.bias_instability_rad_s * flicker_gain_(j) * rng_.Normal();
            out(i, k) += s;
          }
        }
      }
    }
  }
  if (options_.profile.kind != RateProfile::Kind::kZero || true_rate != nullptr) {
    if (true_rate) true_rate->resize(n);
    for (Eigen::Index k = 0; k < n; ++k) {
      const double w = options_.profile.RateAt(static_cast<double>(k_ + k) * T_);
      out.col(k).array() += w;
      if (true_rate) (*true_rate)(k) = w;
    }
  }
  k_ += n;
}

}  // namespace vgyro
