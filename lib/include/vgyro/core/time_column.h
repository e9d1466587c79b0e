// vgyro/core/time_column.h: a record's time column held exactly in 0.4-4.4 bytes an epoch instead of 8.
//
// The epochs are stored in blocks of 64; the last, unfinished block is kept as doubles until it is full. A full
// block is coded against a prediction of its times, in whichever of two forms needs the narrower codes:
// - binary: p_j = first + j step (first = its first time, step = (t_63 - t_0) / 63 or t_1 - t_0, the same
//   expression when it is read), each time stored as the difference of its bit pattern from p_j's;
// - decimal (time stamps printed with d <= 12 decimals): every time is exactly m / 10^d for an integer m
//   (checked bit for bit), predicted as m_0 + j (m_63 - m_0) / 63 in integers; each m stored as its difference.
// The differences of a block take 0 (all zero: a regular decimal grid), 1, 2 or 4 bytes each, the narrowest width
// that fits all 63; a block that fits none (a gap, a binade change the prediction cannot follow) keeps its
// times as doubles. Each block costs 24 bytes beside its codes (0.375 bytes an epoch), so a regular grid takes
// ~0.4-1.4 bytes an epoch, jitter of 1e-6..1e-3 s on 6-9 decimals ~1.4-4.4, the worst case 8.4. Every time
// reads back bit-identical to the value appended, in O(1) (a per-block offset).
//
// Example:
//   vgyro::TimeColumn t;
//   for (int k = 0; k < 1000; ++k) t.Append(0.01 * k);
//   double t5 = t(5);                      // == 0.01 * 5, bit for bit
//   Eigen::VectorXd v = t.ToVector();
#ifndef VGYRO_CORE_TIME_COLUMN_H_
#define VGYRO_CORE_TIME_COLUMN_H_

#include <cstddef>
#include <cstdint>

#include <Eigen/Core>

namespace vgyro {

class TimeColumn {
 public:
  TimeColumn() = default;
  // A plain column (the vector's storage, moved in).
  explicit TimeColumn(Eigen::VectorXd times);

  void Append(double t);
  // Capacity for n epochs (the plain array; compact: the block table, and the codes at the bytes an epoch the
  // blocks so far took), grown without slack; the reader grows it with the record.
  void Reserve(std::int64_t n);
  void ShrinkToFit();

  std::int64_t size() const { return n_; }
  bool empty() const { return n_ == 0; }
  bool compact() const { return !plain_; }
  double operator()(std::int64_t k) const { return plain_ ? full_[k] : Decode(k); }
  Eigen::VectorXd ToVector() const;
  // Resident bytes (its capacity).
  std::int64_t bytes() const;

 private:
  static constexpr int kBlockBits = 6;
  static constexpr std::int64_t kBlock = std::int64_t{1} << kBlockBits;
  // Per full block, one column of blocks_: its prediction's two numbers (binary: first time and step as
  // doubles; decimal: m_0 and m_63 - m_0 as integers) and where its codes start in code_, with their form and
  // width in the low 8 bits (bits 0-2: width code, 0 / 1 / 2 / 4 bytes or 4: raw doubles; bit 7: decimal,
  // bits 3-6: its d). An Eigen matrix rather than a std::vector: it grows by realloc (no copy beside it).
  double Decode(std::int64_t k) const;
  void EncodeBlock();

  std::int64_t n_ = 0;
  bool plain_ = false;
  Eigen::VectorXd full_;                                 // plain: capacity >= n_
  Eigen::Matrix<std::uint8_t, Eigen::Dynamic, 1> code_;  // compact: the full blocks' codes, capacity
  std::int64_t code_used_ = 0;                           // bytes of code_ in use
  Eigen::Matrix<std::uint64_t, 3, Eigen::Dynamic> blocks_;  // the full blocks, capacity >= num_blocks_
  std::int64_t num_blocks_ = 0;
  double pending_[kBlock] = {};                          // the unfinished block's times
};

}  // namespace vgyro

#endif  // VGYRO_CORE_TIME_COLUMN_H_
