// libFuzzer target: the CSV record reader (plain and gzip), vgyro/core/record_io.h.
// Input: byte 0 = reader options (fuzz_util.h, DecodeFlags), then the file's bytes.
// Properties: no crash / sanitizer report; an accepted record is finite and consistent; streaming in
// chunks gives exactly the whole-file result; an accepted record written back as CSV (17 digits) and
// read again gives the same values bit for bit.
#include <cstddef>
#include <cstdint>

#include "fuzz_util.h"
#include "vgyro/core/record_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const vgyro_fuzz::FuzzFlags flags = vgyro_fuzz::DecodeFlags(data[0]);
  vgyro::ReadOptions options = flags.options;
  options.format = vgyro::RecordFormat::kCsv;
  const std::string path = vgyro_fuzz::ScratchPath("in.csv");
  vgyro_fuzz::WriteFile(path, data + 1, size - 1);

  vgyro::TimingReport timing;
  auto whole = vgyro::ReadRecord(path, options, &timing);
  vgyro_fuzz::FuzzFlags stream_flags = flags;
  stream_flags.options = options;
  vgyro_fuzz::CheckStreamingMatches(path, stream_flags, whole);
  if (!whole.ok()) {
    FUZZ_CHECK(!whole.status().message().empty(), "error without a message");
    return 0;
  }
  vgyro_fuzz::CheckAccepted(*whole, "csv");
  FUZZ_CHECK(timing.epochs == whole->num_epochs(), "timing report epochs");
  (void)timing.Summary();

  // Round trip through the writer, in rad/s so no unit factor is applied twice.
  const std::string out = vgyro_fuzz::ScratchPath("roundtrip.csv");
  vgyro::WriteOptions wopt;
  wopt.format = vgyro::RecordFormat::kCsv;
  const vgyro::Status w = vgyro::WriteRecord(*whole, out, wopt);
  FUZZ_CHECK(w.ok(), "writing an accepted record failed: " + w.ToString());
  vgyro::ReadOptions again;
  again.format = vgyro::RecordFormat::kCsv;
  again.input = whole->kind;
  // Given to the first read, the rate must be given again (a one-row record has no time step to find it).
  if (options.sample_rate_hz > 0) again.sample_rate_hz = options.sample_rate_hz;
  auto back = vgyro::ReadRecord(out, again);
  FUZZ_CHECK(back.ok(), "re-reading the written record failed: " + back.status().ToString());
  FUZZ_CHECK(back->num_epochs() == whole->num_epochs() && back->num_gyros() == whole->num_gyros(), "round trip size");
  FUZZ_CHECK((back->samples.array() == whole->samples.array()).all(), "round trip changed a value");
  FUZZ_CHECK(back->gyro_names == whole->gyro_names, "round trip changed the names");
  return 0;
}
