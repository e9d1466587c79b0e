// Exact covariances of the Allan estimators and confidence bounds (MATH.md §3,
// docs/allan_covariance.md for the derivation).
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "vgyro/allan/allan.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/core/chi_square.h"

namespace vgyro {
namespace {

__extension__ typedef __int128 Int128;  // exact integer sums up to (4 m)^3

// Pieces of lags at least this long are summed with the Gauss rule, shorter ones lag by lag (a larger
// value than any lag gives the plain lag-by-lag sum, for cross-checking).
constexpr std::int64_t kGaussMinLength = 16;

// One box of a second-difference filter: sign/m on the integer interval [lo, hi).
struct Box {
  int sign;
  std::int64_t lo, hi;
};

// d(m) = mean(y[m, 2m)) - mean(y[0, m)).
void Filter(std::int64_t m, Box out[2]) {
  out[0] = {-1, 0, m};
  out[1] = {1, m, 2 * m};
}

// 6 G(x) for the discrete double antidifference of |x|: G(x) = sgn(x) x (x-1) (x-2) / 6.
Int128 G6Discrete(Int128 x) {
  const Int128 v = x * (x - 1) * (x - 2);
  return x < 0 ? -v : v;
}
// 6 G(x) for the continuous second antiderivative of |x|: |x|^3 / 6.
Int128 G6Continuous(Int128 x) {
  const Int128 a = x < 0 ? -x : x;
  return a * a * a;
}

// Covariances at lag h (second filter starts h samples after the first), per unit parameter:
//   rho_r = sum_t f1(t) f2(t - h)                    (white noise of unit variance per sample)
//   rho_q = -1/2 sum sum f1(t) f2(t') |t - t' - h|   (random walk of unit increment variance; the
//           point-sampled covariance min(t, t') reduces to this because each filter sums to zero;
//           interval averaging replaces the double sum by the double integral over unit boxes)
// Both are exact integers over m1 m2 (resp. 12 m1 m2), computed in integer arithmetic:
//   rho_r = r_int / (m1 m2),  rho_q = -s_int / (12 m1 m2).
struct LagCov {
  double r, q;
};
struct LagInt {
  std::int64_t r_int;
  Int128 s_int;
};
LagInt LagIntegers(const Box f1[2], const Box f2[2], std::int64_t h, bool continuous) {
  LagInt out{0, 0};
  for (int u = 0; u < 2; ++u) {
    for (int v = 0; v < 2; ++v) {
      const Box& a = f1[u];
      const Box& b = f2[v];
      const int sign = a.sign * b.sign;
      const std::int64_t lo = std::max(a.lo, b.lo + h);
      const std::int64_t hi = std::min(a.hi, b.hi + h);
      if (hi > lo) out.r_int += sign * (hi - lo);
      Int128 s6;
      if (continuous) {
        s6 = G6Continuous(a.hi - b.lo - h) - G6Continuous(a.lo - b.lo - h) - G6Continuous(a.hi - b.hi - h) +
             G6Continuous(a.lo - b.hi - h);
      } else {
        s6 = G6Discrete(a.hi - b.lo + 1 - h) - G6Discrete(a.lo - b.lo + 1 - h) - G6Discrete(a.hi - b.hi + 1 - h) +
             G6Discrete(a.lo - b.hi + 1 - h);
      }
      out.s_int += sign > 0 ? s6 : -s6;
    }
  }
  return out;
}
LagCov ToLagCov(double r_int, double s_int, std::int64_t m1, std::int64_t m2) {
  const double mm = static_cast<double>(m1) * static_cast<double>(m2);
  return {r_int / mm, -s_int / (12.0 * mm)};
}
LagCov CovarianceAtLag(const Box f1[2], const Box f2[2], std::int64_t h, bool continuous) {
  const LagInt li = LagIntegers(f1, f2, h, continuous);
  return ToLagCov(static_cast<double>(li.r_int), static_cast<double>(li.s_int), f1[0].hi, f2[0].hi);
}

// On a piece of lags between two consecutive breakpoints (LagBreakpoints), r_int is linear and s_int
// cubic in h. PiecePolynomial holds their exact Newton forward differences at a base lag (from the
// exact integer values at base .. base + 3), so they can be evaluated at real lags (Gauss nodes)
// with no cancellation beyond that of the polynomial itself.
struct PiecePolynomial {
  std::int64_t base;
  double r0, r1;          // r_int(base), first difference
  double s0, s1, s2, s3;  // s_int(base), forward differences of order 1..3
  LagCov At(double h, std::int64_t m1, std::int64_t m2) const {
    const double t = h - static_cast<double>(base);
    const double s = s0 + t * (s1 + 0.5 * (t - 1.0) * (s2 + (t - 2.0) / 3.0 * s3));
    return ToLagCov(r0 + t * r1, s, m1, m2);
  }
};
PiecePolynomial MakePiece(const Box f1[2], const Box f2[2], std::int64_t base, bool continuous) {
  LagInt v[4];
  for (int i = 0; i < 4; ++i) v[i] = LagIntegers(f1, f2, base + i, continuous);
  const Int128 d1[3] = {v[1].s_int - v[0].s_int, v[2].s_int - v[1].s_int, v[3].s_int - v[2].s_int};
  const Int128 d2[2] = {d1[1] - d1[0], d1[2] - d1[1]};
  PiecePolynomial p;
  p.base = base;
  p.r0 = static_cast<double>(v[0].r_int);
  p.r1 = static_cast<double>(v[1].r_int - v[0].r_int);
  p.s0 = static_cast<double>(v[0].s_int);
  p.s1 = static_cast<double>(d1[0]);
  p.s2 = static_cast<double>(d2[0]);
  p.s3 = static_cast<double>(d2[1] - d2[0]);
  return p;
}

// Lags where the piecewise-polynomial form of CovarianceAtLag can change: every box-edge difference
// (overlap corners and zeros of the |x| antiderivatives, shifted by 1 for the discrete ones).
void LagBreakpoints(const Box f1[2], const Box f2[2], bool continuous, std::vector<std::int64_t>* out) {
  for (int u = 0; u < 2; ++u) {
    for (int v = 0; v < 2; ++v) {
      const Box& a = f1[u];
      const Box& b = f2[v];
      for (std::int64_t d : {a.hi - b.hi, a.lo - b.lo, a.hi - b.lo, a.lo - b.hi}) {
        out->push_back(d);
        if (!continuous) out->push_back(d + 1);
      }
    }
  }
}

// Four-point Gauss rule for the uniform measure on {0, 1, ..., L-1} (exact for polynomials of
// degree <= 7): Golub-Welsch on the Jacobi matrix of the discrete Chebyshev (Gram) polynomials,
// alpha = (L-1)/2, beta_k = k^2 (L^2 - k^2) / (4 (4 k^2 - 1)). Needs L >= 4.
void DiscreteGauss4(std::int64_t L, double nodes[4], double weights[4]) {
  const double l = static_cast<double>(L);
  Eigen::Matrix4d J = Eigen::Matrix4d::Zero();
  for (int k = 0; k < 4; ++k) J(k, k) = 0.5 * (l - 1.0);
  for (int k = 1; k < 4; ++k) {
    const double kk = static_cast<double>(k) * k;
    const double beta = kk * (l * l - kk) / (4.0 * (4.0 * kk - 1.0));
    J(k, k - 1) = J(k - 1, k) = std::sqrt(beta);
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(J);
  for (int i = 0; i < 4; ++i) {
    nodes[i] = eig.eigenvalues()(i);
    weights[i] = l * eig.eigenvectors()(0, i) * eig.eigenvectors()(0, i);
  }
}

// x, y with b x - a y = 1 for coprime a, b >= 1 (extended Euclid on b x + a (-y) = 1).
void SolveUnit(std::int64_t a, std::int64_t b, std::int64_t* x, std::int64_t* y) {
  std::int64_t old_r = b, r = a, old_s = 1, s = 0, old_t = 0, t = 1;
  while (r != 0) {
    const std::int64_t q = old_r / r;
    std::int64_t tmp = old_r - q * r; old_r = r; r = tmp;
    tmp = old_s - q * s; old_s = s; s = tmp;
    tmp = old_t - q * t; old_t = t; t = tmp;
  }
  // b old_s + a old_t = old_r = 1
  *x = old_s;
  *y = -old_t;
}

std::int64_t FloorDiv(std::int64_t a, std::int64_t b) {
  std::int64_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}
std::int64_t CeilDiv(std::int64_t a, std::int64_t b) { return -FloorDiv(-a, b); }

CovarianceKernel FromSums(double srr, double sqq, double srq, double n1, double n2) {
  CovarianceKernel k;
  k.c_r = srr / (2.0 * n1 * n2);
  k.c_q = sqq / (2.0 * n1 * n2);
  k.c_x = srq / (n1 * n2);
  return k;
}

}  // namespace

CovarianceKernel EstimatorKernel(AllanEstimator estimator, std::int64_t num_samples, std::int64_t m1,
                                 std::int64_t m2, RandomWalkSampling sampling) {
  if (m1 > m2) std::swap(m1, m2);
  VGYRO_DCHECK(m1 >= 1 && num_samples >= 2 * m2);
  const bool continuous = sampling == RandomWalkSampling::kIntervalAverage;
  Box f1[2], f2[2];
  Filter(m1, f1);
  Filter(m2, f2);
  const std::int64_t n = num_samples;
  double srr = 0.0, sqq = 0.0, srq = 0.0;
  if (estimator == AllanEstimator::kOverlapping) {
    // Starts a = 0..n1-1 and b = 0..n2-1; w(h) = number of pairs with b - a = h, lags with any support
    // h = -2 m2 .. 2 m1. The summands w c^2 are piecewise polynomials of degree <= 7 in h; short pieces
    // are summed lag by lag, long ones exactly with a 4-point discrete Gauss rule: O(1) per pair.
    const std::int64_t n1 = n - 2 * m1 + 1, n2 = n - 2 * m2 + 1;
    const std::int64_t h_min = std::max(-2 * m2, 1 - n1), h_max = std::min(2 * m1, n2 - 1);
    std::vector<std::int64_t> cuts;
    LagBreakpoints(f1, f2, continuous, &cuts);
    cuts.push_back(n2 - n1);  // breakpoints of w(h)
    cuts.push_back(0);
    cuts.push_back(h_min);
    cuts.push_back(h_max + 1);
    std::sort(cuts.begin(), cuts.end());
    cuts.erase(std::unique(cuts.begin(), cuts.end()), cuts.end());
    auto weight = [&](double h, std::int64_t h_ref) {  // w on the piece of h_ref (linear there)
      const double hi = (n1 <= n2 - h_ref) ? static_cast<double>(n1) : static_cast<double>(n2) - h;
      const double lo = (h_ref < 0) ? -h : 0.0;
      return hi - lo;
    };
    auto add = [&](double wd, const LagCov& c) {
      srr += wd * c.r * c.r;
      sqq += wd * c.q * c.q;
      srq += wd * c.r * c.q;
    };
    for (size_t p = 0; p + 1 < cuts.size(); ++p) {
      const std::int64_t lo = std::max(cuts[p], h_min), hi = std::min(cuts[p + 1] - 1, h_max);
      if (hi < lo) continue;
      const std::int64_t len = hi - lo + 1;
      if (len <= kGaussMinLength) {
        for (std::int64_t h = lo; h <= hi; ++h) {
          const std::int64_t w = std::min(n1, n2 - h) - std::max<std::int64_t>(0, -h);
          if (w > 0) add(static_cast<double>(w), CovarianceAtLag(f1, f2, h, continuous));
        }
        continue;
      }
      const std::int64_t h_ref = lo + len / 2;
      const PiecePolynomial piece = MakePiece(f1, f2, h_ref - 1, continuous);
      double nodes[4], weights[4];
      DiscreteGauss4(len, nodes, weights);
      for (int i = 0; i < 4; ++i) {
        const double h = static_cast<double>(lo) + nodes[i];
        add(weights[i] * weight(h, h_ref), piece.At(h, m1, m2));
      }
    }
    return FromSums(srr, sqq, srq, static_cast<double>(n1), static_cast<double>(n2));
  }
  // Non-overlapping: starts a m1 (a < n1) and b m2 (b < n2); lag h = b m2 - a m1 = g0 k.
  const std::int64_t n1 = n / m1 - 1, n2 = n / m2 - 1;
  const std::int64_t g0 = std::gcd(m1, m2);
  const std::int64_t alpha = m1 / g0, beta = m2 / g0;
  std::int64_t x = 0, y = 0;
  SolveUnit(alpha, beta, &x, &y);  // beta x - alpha y = 1
  for (std::int64_t k = CeilDiv(-2 * m2, g0); k <= FloorDiv(2 * m1, g0); ++k) {
    // beta b - alpha a = k: b = k x + alpha t, a = k y + beta t.
    const std::int64_t a0 = k * y, b0 = k * x;
    const std::int64_t t_lo = std::max(CeilDiv(-a0, beta), CeilDiv(-b0, alpha));
    const std::int64_t t_hi = std::min(FloorDiv(n1 - 1 - a0, beta), FloorDiv(n2 - 1 - b0, alpha));
    if (t_hi < t_lo) continue;
    const LagCov c = CovarianceAtLag(f1, f2, g0 * k, continuous);
    const double wd = static_cast<double>(t_hi - t_lo + 1);
    srr += wd * c.r * c.r;
    sqq += wd * c.q * c.q;
    srq += wd * c.r * c.q;
  }
  return FromSums(srr, sqq, srq, static_cast<double>(n1), static_cast<double>(n2));
}

CovarianceKernel PaperOctaveKernel(std::int64_t num_samples, std::int64_t m1, std::int64_t m2) {
  if (m1 > m2) std::swap(m1, m2);
  const double M1 = static_cast<double>(num_samples / m1), M2 = static_cast<double>(num_samples / m2);
  const double p = static_cast<double>(m2) / static_cast<double>(m1);
  const double mm = static_cast<double>(m1);
  const double den = (M1 - 1.0) * (M2 - 1.0) * p * p;
  CovarianceKernel k;
  k.c_r = (3.0 * M2 - 4.0) / (den * mm * mm);
  k.c_q = mm * mm * ((12.0 * p * p * p - 6.0 * p + 3.0) * M2 - 2.0 * (6.0 * p * p * p - 3.0 * p + 2.0)) / (36.0 * den);
  k.c_x = ((6.0 * p - 3.0) * M2 - 6.0 * p + 4.0) / (3.0 * den);
  return k;
}

double AllanEntryCovariance(const CovarianceKernel& kernel, const Eigen::MatrixXd& R, const Eigen::MatrixXd& Q,
                            int i, int j, int k, int l) {
  return 0.5 * kernel.c_r * (R(i, k) * R(j, l) + R(i, l) * R(j, k)) +
         0.5 * kernel.c_q * (Q(i, k) * Q(j, l) + Q(i, l) * Q(j, k)) +
         0.25 * kernel.c_x * (R(i, k) * Q(j, l) + Q(i, k) * R(j, l) + R(i, l) * Q(j, k) + Q(i, l) * R(j, k));
}

AllanKernelTable ComputeKernelTable(AllanEstimator estimator, std::int64_t num_samples,
                                    const std::vector<std::int64_t>& m, RandomWalkSampling sampling) {
  AllanKernelTable table;
  table.estimator = estimator;
  table.num_samples = num_samples;
  table.m = m;
  const size_t s = m.size();
  table.kernels.resize(s * s);
  for (size_t a = 0; a < s; ++a) {
    for (size_t b = a; b < s; ++b) {
      table.kernels[a * s + b] = EstimatorKernel(estimator, num_samples, m[a], m[b], sampling);
      table.kernels[b * s + a] = table.kernels[a * s + b];
    }
  }
  return table;
}

std::vector<AllanEntry> AllanEntries(int num_gyros, size_t num_scales, bool off_diagonal) {
  std::vector<AllanEntry> out;
  for (size_t s = 0; s < num_scales; ++s) {
    for (int i = 0; i < num_gyros; ++i) {
      for (int j = i; j < num_gyros; ++j) {
        if (j != i && !off_diagonal) continue;
        out.push_back({static_cast<int>(s), i, j});
      }
    }
  }
  return out;
}

Eigen::MatrixXd AllanEstimateCovariance(const AllanKernelTable& table, const Eigen::MatrixXd& R_d,
                                        const Eigen::MatrixXd& Q_d, const std::vector<AllanEntry>& entries) {
  const Eigen::Index n = static_cast<Eigen::Index>(entries.size());
  Eigen::MatrixXd c(n, n);
  for (Eigen::Index p = 0; p < n; ++p) {
    const AllanEntry& e = entries[static_cast<size_t>(p)];
    for (Eigen::Index q = p; q < n; ++q) {
      const AllanEntry& f = entries[static_cast<size_t>(q)];
      const double v = AllanEntryCovariance(table.at(static_cast<size_t>(e.scale), static_cast<size_t>(f.scale)),
                                                 R_d, Q_d, e.i, e.j, f.i, f.j);
      c(p, q) = v;
      c(q, p) = v;
    }
  }
  return c;
}

Eigen::MatrixXd AllanCovarianceMean(const Eigen::MatrixXd& R_d, const Eigen::MatrixXd& Q_d, std::int64_t m,
                                    RandomWalkSampling sampling) {
  const double md = static_cast<double>(m);
  Eigen::MatrixXd mean = R_d / md + Q_d * (md / 3.0);
  if (sampling == RandomWalkSampling::kPoint) mean += Q_d / (6.0 * md);
  return mean;
}

// ---------------------------------------------------------------------------------------------
// Confidence bounds.

SimpleAllanFit FitSimpleAllanModel(const AllanCovarianceSet& set) {
  const int g = set.num_gyros();
  SimpleAllanFit fit;
  fit.R_d = Eigen::VectorXd::Zero(g);
  fit.Q_d = Eigen::VectorXd::Zero(g);
  const size_t s = set.num_scales();
  for (int i = 0; i < g; ++i) {
    // Weighted rows: h = [1/m, m/3] / AV, target 1 (relative residuals).
    Eigen::MatrixXd H(static_cast<Eigen::Index>(s), 2);
    Eigen::VectorXd t(static_cast<Eigen::Index>(s));
    Eigen::Index rows = 0;
    for (size_t k = 0; k < s; ++k) {
      const double av = set.ac[k](i, i);
      if (!(av > 0.0)) continue;
      const double md = static_cast<double>(set.m[k]);
      H(rows, 0) = 1.0 / (md * av);
      H(rows, 1) = md / (3.0 * av);
      t(rows) = 1.0;
      ++rows;
    }
    if (rows == 0) continue;
    const Eigen::MatrixXd Hr = H.topRows(rows);
    const Eigen::VectorXd tr = t.head(rows);
    double best_cost = std::numeric_limits<double>::infinity();
    Eigen::Vector2d best = Eigen::Vector2d::Zero();
    auto consider = [&](const Eigen::Vector2d& x) {
      if (x(0) < 0.0 || x(1) < 0.0) return;
      const double cost = (Hr * x - tr).squaredNorm();
      if (cost < best_cost) { best_cost = cost; best = x; }
    };
    if (rows >= 2) {
      const Eigen::Matrix2d A = Hr.transpose() * Hr;
      const Eigen::Vector2d b = Hr.transpose() * tr;
      Eigen::LDLT<Eigen::Matrix2d> ldlt(A);
      if (ldlt.info() == Eigen::Success) consider(ldlt.solve(b));
    }
    for (int c = 0; c < 2; ++c) {  // one-term fits (the active-set alternatives)
      const double hh = Hr.col(c).squaredNorm();
      if (hh > 0.0) {
        Eigen::Vector2d x = Eigen::Vector2d::Zero();
        x(c) = std::max(0.0, Hr.col(c).dot(tr) / hh);
        consider(x);
      }
    }
    fit.R_d(i) = best(0);
    fit.Q_d(i) = best(1);
  }
  return fit;
}

StatusOr<AllanDeviationBounds> AllanConfidenceBounds(const AllanCovarianceSet& set, const Eigen::MatrixXd& R_d,
                                                     const Eigen::MatrixXd& Q_d, RandomWalkSampling sampling) {
  const int g = set.num_gyros();
  if (R_d.rows() != g || R_d.cols() != g || Q_d.rows() != g || Q_d.cols() != g) {
    return InvalidArgumentError("model matrices must be " + std::to_string(g) + " x " + std::to_string(g));
  }
  const Eigen::Index s = static_cast<Eigen::Index>(set.num_scales());
  AllanDeviationBounds out;
  out.adev.resize(s, g);
  out.adev_lo.resize(s, g);
  out.adev_hi.resize(s, g);
  out.edf.resize(s, g);
  out.av_sigma.resize(s, g);
  const double conf = 0.682689492137086;  // 1 sigma
  for (Eigen::Index k = 0; k < s; ++k) {
    const std::int64_t m = set.m[static_cast<size_t>(k)];
    const bool pooled = !set.segment_lengths.empty();  // segmented record (vgyro/allan/segmented_allan.h)
    if ((pooled ? PooledTermCount(set.estimator, set.segment_lengths, m)
                : AllanTermCount(set.estimator, set.num_samples, m)) < 1) {
      return OutOfRangeError("scale m = " + std::to_string(m) + " has no terms for " +
                             std::to_string(set.num_samples) + " samples");
    }
    const CovarianceKernel kern = pooled ? PooledEstimatorKernel(set.estimator, set.segment_lengths, m, m, sampling)
                                         : EstimatorKernel(set.estimator, set.num_samples, m, m, sampling);
    const Eigen::MatrixXd mean = AllanCovarianceMean(R_d, Q_d, m, sampling);
    for (int i = 0; i < g; ++i) {
      const double av = set.ac[static_cast<size_t>(k)](i, i);
      const double var = AllanEntryCovariance(kern, R_d, Q_d, i, i, i, i);
      const double e = mean(i, i);
      out.adev(k, i) = std::sqrt(std::max(0.0, av));
      out.av_sigma(k, i) = std::sqrt(std::max(0.0, var));
      if (!(var > 0.0) || !(e > 0.0)) {
        out.edf(k, i) = std::numeric_limits<double>::infinity();
        out.adev_lo(k, i) = out.adev(k, i);
        out.adev_hi(k, i) = out.adev(k, i);
        continue;
      }
      const double edf = 2.0 * e * e / var;
      out.edf(k, i) = edf;
      const double chi_hi = ChiSquareQuantile(0.5 + 0.5 * conf, edf);
      const double chi_lo = ChiSquareQuantile(0.5 - 0.5 * conf, edf);
      out.adev_lo(k, i) = std::sqrt(std::max(0.0, av) * edf / chi_hi);
      out.adev_hi(k, i) = std::sqrt(std::max(0.0, av) * edf / chi_lo);
    }
  }
  return out;
}

StatusOr<AllanDeviationBounds> AllanConfidenceBounds(const AllanCovarianceSet& set) {
  const SimpleAllanFit fit = FitSimpleAllanModel(set);
  return AllanConfidenceBounds(set, Eigen::MatrixXd(fit.R_d.asDiagonal()), Eigen::MatrixXd(fit.Q_d.asDiagonal()));
}

}  // namespace vgyro
