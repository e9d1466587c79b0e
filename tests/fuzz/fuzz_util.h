// Shared helpers of the libFuzzer targets (tests/fuzz/fuzz_*.cc).
//
// The readers under test take a path, so each input is written to a scratch file in a per-process
// directory under $TMPDIR (run_fuzzers.sh points it at /dev/shm when it can). The first byte of every
// input selects reader options (FuzzFlags), so the fuzzer explores them together with the bytes.
// A property that fails (a successful read returning non-finite data, a round trip that changes
// values, chunked and whole reads that disagree) aborts with a message: libFuzzer records that as a crash.
#ifndef VGYRO_TESTS_FUZZ_FUZZ_UTIL_H_
#define VGYRO_TESTS_FUZZ_FUZZ_UTIL_H_

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/record_io.h"
#include "vgyro/core/units.h"

namespace vgyro_fuzz {

[[noreturn]] inline void Fail(const std::string& what) {
  std::fprintf(stderr, "FUZZ PROPERTY FAILED: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}
#define FUZZ_CHECK(cond, what)                                                  \
  do {                                                                          \
    if (!(cond)) ::vgyro_fuzz::Fail(std::string(#cond) + ": " + (what));        \
  } while (0)

// A scratch directory made once per process, removed at exit.
inline const std::string& ScratchDir() {
  static const std::string dir = [] {
    const char* base = std::getenv("TMPDIR");
    std::string tmpl = std::string(base != nullptr && *base != '\0' ? base : "/tmp") + "/vgyro-fuzz.XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    if (mkdtemp(buf.data()) == nullptr) Fail("mkdtemp " + tmpl);
    std::string d(buf.data());
    static std::string cleanup_dir;
    cleanup_dir = d;
    std::atexit([] {
      const std::string cmd = "rm -rf '" + cleanup_dir + "'";
      if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "could not remove %s\n", cleanup_dir.c_str());
    });
    return d;
  }();
  return dir;
}

inline std::string ScratchPath(const std::string& name) { return ScratchDir() + "/" + name; }

inline void WriteFile(const std::string& path, const std::uint8_t* data, size_t size) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) Fail("cannot write " + path);
  if (size > 0 && std::fwrite(data, 1, size, f) != size) Fail("short write " + path);
  if (std::fclose(f) != 0) Fail("close " + path);
}

// Reader options chosen by the first input byte:
//   bit 0      sample_rate_hz = 100 (else 0: taken from the file)
//   bits 1-2   rate unit: rad/s, deg/s, deg/h, rad/s
//   bit 3      angle input
//   bit 4      keep only the column "g1" (ReadOptions::columns)
//   bits 5-7   streaming chunk size: 1, 2, 3, 7, 64, 1000, 4096, 65536 epochs
struct FuzzFlags {
  vgyro::ReadOptions options;
  Eigen::Index chunk = 1;
};

inline FuzzFlags DecodeFlags(std::uint8_t b) {
  FuzzFlags f;
  if (b & 1u) f.options.sample_rate_hz = 100.0;
  switch ((b >> 1) & 3u) {
    case 1: f.options.rate_unit = vgyro::RateUnit::kDegPerS; break;
    case 2: f.options.rate_unit = vgyro::RateUnit::kDegPerH; break;
    default: f.options.rate_unit = vgyro::RateUnit::kRadPerS; break;
  }
  if (b & 8u) f.options.input = vgyro::InputKind::kAngle;
  if (b & 16u) f.options.columns = {"g1"};
  static const Eigen::Index kChunks[8] = {1, 2, 3, 7, 64, 1000, 4096, 65536};
  f.chunk = kChunks[(b >> 5) & 7u];
  return f;
}

// Checks a record that a reader accepted: consistent sizes, T finite > 0, finite values.
inline void CheckAccepted(const vgyro::GyroRecord& rec, const std::string& what) {
  FUZZ_CHECK(rec.num_gyros() > 0, what);
  FUZZ_CHECK(rec.num_epochs() > 0, what);
  FUZZ_CHECK(static_cast<int>(rec.gyro_names.size()) == rec.num_gyros(), what);
  FUZZ_CHECK(rec.sample_period_s > 0.0 && rec.sample_period_s < 1e300, what);
  FUZZ_CHECK(rec.samples.allFinite(), what + ": accepted a non-finite value");
  FUZZ_CHECK(rec.time_s.size() == 0 || rec.time_s.size() == rec.num_epochs(), what);
  FUZZ_CHECK(rec.time_s.allFinite(), what);
  const vgyro::Status v = rec.Validate();
  FUZZ_CHECK(v.ok(), what + ": " + v.ToString());
}

// Streams the file with the given chunk size and checks it gives exactly what ReadRecord gave
// (or fails at the same time ReadRecord did).
inline void CheckStreamingMatches(const std::string& path, const FuzzFlags& flags,
                                  const vgyro::StatusOr<vgyro::GyroRecord>& whole) {
  auto reader = vgyro::RecordReader::Open(path, flags.options);
  if (!reader.ok()) {
    FUZZ_CHECK(!whole.ok(), "Open failed but ReadRecord succeeded: " + reader.status().ToString());
    return;
  }
  Eigen::MatrixXd chunk;
  Eigen::Index total = 0;
  while (true) {
    auto n = (*reader)->Next(&chunk, flags.chunk);
    if (!n.ok()) {
      FUZZ_CHECK(!whole.ok(), "chunked read failed but ReadRecord succeeded: " + n.status().ToString());
      return;
    }
    if (*n == 0) break;
    FUZZ_CHECK(*n <= flags.chunk, "Next returned more than asked");
    FUZZ_CHECK(chunk.rows() == (*reader)->num_gyros(), "chunk rows");
    if (whole.ok()) {
      FUZZ_CHECK(total + *n <= whole->num_epochs(), "chunked read returned more epochs than ReadRecord");
      // Bitwise equality, NaN-safe: both must be the same parse of the same text.
      FUZZ_CHECK((chunk.leftCols(*n).array() == whole->samples.middleCols(total, *n).array()).all(),
                 "chunked read differs from ReadRecord at epoch >= " + std::to_string(total));
    }
    total += *n;
  }
  FUZZ_CHECK(whole.ok(), "ReadRecord failed (" + whole.status().ToString() + ") but the chunked read succeeded");
  {
    FUZZ_CHECK(total == whole->num_epochs(), "chunked read returned " + std::to_string(total) + " epochs, ReadRecord " +
                                                  std::to_string(whole->num_epochs()));
    FUZZ_CHECK((*reader)->sample_period_s() == whole->sample_period_s, "sample period differs");
  }
}

}  // namespace vgyro_fuzz

#endif  // VGYRO_TESTS_FUZZ_FUZZ_UTIL_H_
