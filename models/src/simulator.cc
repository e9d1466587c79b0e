#include "vgyro/models/simulator.h"

#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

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
        !(t.gauss_markov_tau_s >= 0)) {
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

double NormalRng::Uniform() { return static_cast<double>(NextU64() >> 11) * 0x1.0p-53; }

double NormalRng::Normal() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  double u, v, s;
  do {  // Marsaglia polar method
    u = 2.0 * Uniform() - 1.0;
    v = 2.0 * Uniform() - 1.0;
    s = u * u + v * v;
  } while (s >= 1.0 || s == 0.0);
  const double f = std::sqrt(-2.0 * std::log(s) / s);
  spare_ = v * f;
  has_spare_ = true;
  return u * f;
}

void NormalRng::FillNormal(double* out, Eigen::Index n) {
  for (Eigen::Index i = 0; i < n; ++i) out[i] = Normal();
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
  l_r_ = PsdSquareRoot(model.R_per_sample());
  l_q_ = PsdSquareRoot(model.Q_per_sample());
  bias_ = Eigen::VectorXd::Zero(g_);
  terms_ = options.extra_terms.empty() ? model.extra_terms() : options.extra_terms;
  if (terms_.empty()) terms_.assign(static_cast<size_t>(g_), ExtraNoiseTerms{});
  quant_prev_ = Eigen::VectorXd::Zero(g_);
  // Flicker (bias instability) as a bank of Gauss-Markov poles, time constants 4^j T (j = 0..11),
  // equal variances scaled so that the Allan variance at mid-band equals 2 ln2 B^2 / pi.
  const int poles = 12;
  flicker_phi_.resize(poles);
  flicker_gain_.resize(poles);
  double av_unit = 0.0;
  const double tau_mid = T_ * std::pow(4.0, poles / 2.0);
  for (int j = 0; j < poles; ++j) {
    const double tc = T_ * std::pow(4.0, j);
    flicker_phi_(j) = std::exp(-T_ / tc);
    ExtraNoiseTerms unit;
    unit.gauss_markov_sigma_rad_s = 1.0;
    unit.gauss_markov_tau_s = tc;
    const double x = tau_mid / tc;
    av_unit += 1.0 / (x * x) * (2.0 * x - 3.0 + 4.0 * std::exp(-x) - std::exp(-2.0 * x));
  }
  const double flicker_var_per_pole = 2.0 * std::log(2.0) / 3.14159265358979323846 / av_unit;
  for (int j = 0; j < poles; ++j) {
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
  const int blocks = average ? 3 : 2;
  z_.resize(blocks * g_, n);
  rng_.FillNormal(z_.data(), z_.size());
  out.noalias() = l_r_ * z_.topRows(g_);
  Eigen::MatrixXd u = l_q_ * z_.middleRows(g_, g_);
  Eigen::MatrixXd e;
  if (average) e = (l_q_ * z_.bottomRows(g_)) * std::sqrt(1.0 / 12.0);
  for (Eigen::Index k = 0; k < n; ++k) {
    if (average) {
      out.col(k) += bias_ + 0.5 * u.col(k) + e.col(k);
    } else {
      out.col(k) += bias_;
    }
    bias_ += u.col(k);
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
