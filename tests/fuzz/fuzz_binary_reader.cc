// libFuzzer target: the binary record reader with its JSON sidecar, vgyro/core/record_io.h.
// Input: byte 0 = reader options (fuzz_util.h, DecodeFlags), then the sidecar text up to the first NUL
// byte, then the data file's bytes (little-endian float64). No NUL: the whole rest is the sidecar and
// the data file is empty. The data may be gzip data (the reader detects the magic bytes).
// Properties as for the CSV target: no crash; accepted records finite and consistent; streaming equals
// whole-file reading; writing an accepted record as binary and reading it back is exact.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "fuzz_util.h"
#include "vgyro/core/record_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const vgyro_fuzz::FuzzFlags flags = vgyro_fuzz::DecodeFlags(data[0]);
  const std::uint8_t* rest = data + 1;
  const size_t rest_size = size - 1;
  const void* nul = std::memchr(rest, 0, rest_size);
  const size_t sidecar_size = nul != nullptr ? static_cast<size_t>(static_cast<const std::uint8_t*>(nul) - rest) : rest_size;
  const size_t data_offset = nul != nullptr ? sidecar_size + 1 : rest_size;

  const std::string path = vgyro_fuzz::ScratchPath("in.bin");
  vgyro_fuzz::WriteFile(vgyro::SidecarPath(path), rest, sidecar_size);
  vgyro_fuzz::WriteFile(path, rest + data_offset, rest_size - data_offset);

  vgyro_fuzz::FuzzFlags f = flags;
  f.options.format = vgyro::RecordFormat::kBinary;
  vgyro::TimingReport timing;
  auto whole = vgyro::ReadRecord(path, f.options, &timing);
  vgyro_fuzz::CheckStreamingMatches(path, f, whole);
  if (!whole.ok()) {
    FUZZ_CHECK(!whole.status().message().empty(), "error without a message");
    return 0;
  }
  vgyro_fuzz::CheckAccepted(*whole, "binary");
  FUZZ_CHECK(timing.epochs == whole->num_epochs(), "timing report epochs");

  const std::string out = vgyro_fuzz::ScratchPath("roundtrip.bin");
  vgyro::WriteOptions wopt;
  wopt.format = vgyro::RecordFormat::kBinary;
  const vgyro::Status w = vgyro::WriteRecord(*whole, out, wopt);
  FUZZ_CHECK(w.ok(), "writing an accepted record failed: " + w.ToString());
  vgyro::ReadOptions again;
  again.format = vgyro::RecordFormat::kBinary;
  again.input = whole->kind;
  auto back = vgyro::ReadRecord(out, again);
  FUZZ_CHECK(back.ok(), "re-reading the written record failed: " + back.status().ToString());
  FUZZ_CHECK(back->num_epochs() == whole->num_epochs() && back->num_gyros() == whole->num_gyros(), "round trip size");
  FUZZ_CHECK((back->samples.array() == whole->samples.array()).all(), "round trip changed a value");
  FUZZ_CHECK(back->sample_period_s == whole->sample_period_s, "round trip changed the sample period");
  FUZZ_CHECK(back->gyro_names == whole->gyro_names, "round trip changed the names");
  return 0;
}
