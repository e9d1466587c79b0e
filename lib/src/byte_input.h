// lib/src/byte_input.h (internal): the byte source of the record readers. A file or stdin, plain or gzip
// (detected from the magic bytes 1f 8b). Gzip input is inflated here, member after member: a file made of
// several gzip members (cat a.gz b.gz) is read whole, and anything after the last member that is not
// another gzip member (a plain tail, garbage) is refused as kDataLoss instead of being ignored.
#ifndef VGYRO_LIB_SRC_BYTE_INPUT_H_
#define VGYRO_LIB_SRC_BYTE_INPUT_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vgyro/core/status.h"

namespace vgyro::internal {

class ByteInput {
 public:
  // kNotFound (cannot open), kInvalidArgument (a directory).
  static StatusOr<std::unique_ptr<ByteInput>> Open(const std::string& path);
  ~ByteInput();
  ByteInput(const ByteInput&) = delete;
  ByteInput& operator=(const ByteInput&) = delete;

  // Reads up to n bytes (fewer only at the end); 0 at the end. kDataLoss for corrupt or truncated gzip data
  // and for trailing bytes after the last gzip member.
  StatusOr<std::size_t> Read(char* out, std::size_t n);
  // As Read, but returns as soon as some bytes are there (1..n; 0 only at the end): a pipe that delivers
  // slowly is streamed, not waited on until n bytes have arrived.
  StatusOr<std::size_t> ReadSome(char* out, std::size_t n);
  // Valid after the first Read.
  bool compressed() const { return gzip_; }
  // Size of a plain regular file, else -1.
  std::int64_t plain_file_size() const { return gzip_ ? -1 : file_size_; }

 private:
  ByteInput() = default;
  StatusOr<std::size_t> ReadRaw(char* out, std::size_t n);  // one read(2) from the descriptor (0: end)
  Status Sniff();
  StatusOr<std::size_t> Inflate(char* out, std::size_t n, bool some);
  std::string name_;
  int fd_ = -1;
  bool sniffed_ = false, gzip_ = false, raw_eof_ = false, done_ = false;
  std::int64_t file_size_ = -1;
  std::vector<unsigned char> in_;  // compressed bytes read ahead (gzip) or sniffed bytes (plain)
  std::size_t in_pos_ = 0, in_end_ = 0;
  std::uint64_t raw_offset_ = 0;   // bytes consumed from the descriptor
  void* z_ = nullptr;              // z_stream
  bool member_open_ = false;
};

}  // namespace vgyro::internal

#endif  // VGYRO_LIB_SRC_BYTE_INPUT_H_
