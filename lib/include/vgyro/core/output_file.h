// vgyro/core/output_file.h: an output file that never appears torn under its final name.
//
// A path other than "-" is written to a temporary file in the same folder (".<name>.vgyro-tmp-<pid>-<n>"),
// every write is checked, and Commit() flushes, optionally fsyncs, closes and renames it onto the final
// name (one atomic rename(2)). Without Commit() (an error, an interruption) the destructor removes the
// temporary file and the previous file under the final name, if any, is left as it was.
// "-" is standard output, written in place (progressively); its write errors are reported too.
// Errors: kNotFound (cannot create the file: missing folder, permissions), kDataLoss (a write, flush,
// close or rename failed: disk full, file size limit, closed stdout, broken pipe).
//
// Example:
//   auto out = vgyro::OutputFile::Open("fused.csv", {});
//   (*out)->buffer() += "t_s,rate_rad_s\n";
//   if (auto s = (*out)->MaybeFlush(); !s.ok()) return s;
//   return (*out)->Commit();
#ifndef VGYRO_CORE_OUTPUT_FILE_H_
#define VGYRO_CORE_OUTPUT_FILE_H_

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

#include "vgyro/core/atomic_file.h"  // WriteFileAtomically, SameFile
#include "vgyro/core/status.h"

namespace vgyro {

struct OutputFileOptions {
  bool gzip = false;     // compress (zlib gzip stream)
  int gzip_level = 1;    // 1 (fast) .. 9 (small)
  bool fsync = false;    // fsync(2) the file before the rename (survives a power cut; slower)
};

class OutputFile {
 public:
  static StatusOr<std::unique_ptr<OutputFile>> Open(const std::string& path, const OutputFileOptions& options);
  ~OutputFile();
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;

  // Bytes appended here are written by MaybeFlush() (when the buffer holds >= 1 MiB), Flush() and Commit().
  // Append() of a block of >= kFlushBytes writes what is buffered, then the block directly (no copy).
  std::string& buffer() { return buf_; }
  Status MaybeFlush() { return buf_.size() >= kFlushBytes ? Flush() : OkStatus(); }
  Status Flush();
  Status Append(std::string_view bytes);
  // Flush, fsync (if asked), close, rename onto the final name. Idempotent; the first error sticks.
  Status Commit();
  // Drops the output: the temporary file is removed (stdout: what was written stays written).
  void Abandon();
  const std::string& path() const { return path_; }
  std::size_t bytes_written() const { return bytes_written_; }

  static constexpr std::size_t kFlushBytes = std::size_t{1} << 20;

 private:
  OutputFile() = default;
  Status WriteRaw(const char* p, std::size_t n);
  std::string path_, tmp_path_;
  int fd_ = -1;
  void* gz_ = nullptr;  // gzFile
  bool fsync_ = false;
  bool done_ = false;
  std::string buf_;
  Status error_;
  std::size_t bytes_written_ = 0;
};

}  // namespace vgyro

#endif  // VGYRO_CORE_OUTPUT_FILE_H_
