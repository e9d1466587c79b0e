// vgyro/core/time_column.h: a record's time column held exactly in about 1.2 bytes an epoch instead of 8.
//
// The epochs are stored in blocks of 64. Each block keeps its first time and its first step (second time less the
// first) exactly; every later time t_k of the block is predicted as p = first + j step (j = k mod 64, the same
// expression when it is read) and stored as the difference of the bit patterns of t_k and p when it fits in a signed byte (a
// regular grid of decimal time stamps is a few units in the last place off such a prediction). A block where
// one time does not fit (a gap, jitter) keeps its 64 times as doubles; a change of the sample rate costs the
// block where it happens. When more than 1/8 of
// the epochs are in such blocks the column turns into a plain array of doubles. Either way every time reads
// back bit-identical to the value appended.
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
#include <vector>

#include <Eigen/Core>

namespace vgyro {

class TimeColumn {
 public:
  TimeColumn() = default;
  // A plain column (the vector's storage, moved in).
  explicit TimeColumn(Eigen::VectorXd times);

  void Append(double t);
  // Capacity for n epochs (the plain array, or the bytes of the compact form), grown without slack; the reader
  // grows it with the record.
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
  double Decode(std::int64_t k) const;
  void MakeBlockRaw(std::int64_t block);
  void MakePlain();

  std::int64_t n_ = 0;
  bool plain_ = false;
  Eigen::VectorXd full_;                            // plain: capacity >= n_
  Eigen::Matrix<std::int8_t, Eigen::Dynamic, 1> code_;  // compact: bit-pattern differences, capacity >= n_
  std::vector<double> first_;                       // per block: its first time
  std::vector<double> step_;                        // per block: its second time less its first
  std::vector<std::int32_t> raw_;                   // per block: offset of its times in raw_times_, or -1
  std::vector<double> raw_times_;
  std::int64_t raw_epochs_ = 0;
};

}  // namespace vgyro

#endif  // VGYRO_CORE_TIME_COLUMN_H_
