// OutputFile (see output_file.h): temporary file in the final folder, checked writes, rename on Commit.
#include "vgyro/core/output_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

namespace vgyro {
namespace {

std::string Shown(const std::string& path) { return path == "-" ? "<stdout>" : path; }

}  // namespace

StatusOr<std::unique_ptr<OutputFile>> OutputFile::Open(const std::string& path, const OutputFileOptions& options) {
  std::unique_ptr<OutputFile> out(new OutputFile());
  out->path_ = path;
  out->fsync_ = options.fsync;
  int fd = 1;
  if (path != "-") {
    if (path.empty()) return InvalidArgumentError("empty output file name");
    struct stat st;
    if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) {
      return InvalidArgumentError(path + ": is a directory, not an output file");
    }
    out->tmp_path_ = TemporaryPathFor(path);
    fd = ::open(out->tmp_path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0) {
      const int e = errno;
      out->tmp_path_.clear();
      return NotFoundError(path + ": cannot open for writing: " + std::strerror(e));
    }
    out->fd_ = fd;
  }
  if (options.gzip) {
    const int gfd = path == "-" ? ::dup(1) : fd;
    const std::string mode = "wb" + std::to_string(std::clamp(options.gzip_level, 1, 9));
    gzFile gz = gfd < 0 ? nullptr : gzdopen(gfd, mode.c_str());
    if (gz == nullptr) {
      if (gfd >= 0) ::close(gfd);
      out->fd_ = -1;
      out->Abandon();
      return InternalError(Shown(path) + ": zlib could not open the output stream");
    }
    out->gz_ = gz;
    out->fd_ = -1;  // owned by gz_ now
  } else {
    out->fd_ = fd;
  }
  out->buf_.reserve(kFlushBytes + 4096);
  return out;
}

OutputFile::~OutputFile() {
  if (!done_) Abandon();
}

Status OutputFile::WriteRaw(const char* p, std::size_t left) {
  while (left > 0) {
    if (gz_ != nullptr) {
      const unsigned want = static_cast<unsigned>(std::min<std::size_t>(left, std::size_t{1} << 30));
      const int w = gzwrite(static_cast<gzFile>(gz_), p, want);
      if (w <= 0) {
        int err = 0;
        const char* msg = gzerror(static_cast<gzFile>(gz_), &err);
        const int e = errno;
        return DataLossError(Shown(path_) + ": write failed (gzip: " + (msg ? msg : "?") +
                             (err == Z_ERRNO ? std::string(", ") + std::strerror(e) : std::string()) + ")");
      }
      p += w;
      left -= static_cast<std::size_t>(w);
      bytes_written_ += static_cast<std::size_t>(w);
    } else {
      const ssize_t w = ::write(fd_, p, left);
      if (w < 0) {
        if (errno == EINTR) continue;
        const int e = errno;
        return DataLossError(Shown(path_) + ": write failed: " + std::strerror(e));
      }
      if (w == 0) return DataLossError(Shown(path_) + ": write failed (no progress)");
      p += w;
      left -= static_cast<std::size_t>(w);
      bytes_written_ += static_cast<std::size_t>(w);
    }
  }
  return OkStatus();
}

Status OutputFile::Flush() {
  if (!error_.ok()) return error_;
  if (done_) return error_ = InternalError(Shown(path_) + ": write after commit");
  Status s = WriteRaw(buf_.data(), buf_.size());
  buf_.clear();
  if (!s.ok()) error_ = s;
  return s;
}

Status OutputFile::Append(std::string_view bytes) {
  if (bytes.size() < kFlushBytes) {
    buf_.append(bytes.data(), bytes.size());
    return MaybeFlush();
  }
  // A large block goes to the file directly (no copy through the buffer, which stays ~1 MiB): what is
  // buffered first, then the block, in order.
  VGYRO_RETURN_IF_ERROR(Flush());
  Status s = WriteRaw(bytes.data(), bytes.size());
  if (!s.ok()) error_ = s;
  return s;
}

Status OutputFile::Commit() {
  if (done_) return error_;
  Status s = Flush();
  if (gz_ != nullptr) {
    // gzclose flushes the deflate stream and closes the descriptor.
    const int rc = gzclose(static_cast<gzFile>(gz_));
    gz_ = nullptr;
    if (rc != Z_OK && s.ok()) s = DataLossError(Shown(path_) + ": write failed (gzip close)");
    if (s.ok() && fsync_ && !tmp_path_.empty()) {
      const int fd = ::open(tmp_path_.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd < 0 || ::fsync(fd) != 0) s = DataLossError(Shown(path_) + ": fsync failed: " + std::strerror(errno));
      if (fd >= 0) ::close(fd);
    }
  } else if (path_ != "-") {
    if (s.ok() && fsync_ && ::fsync(fd_) != 0) s = DataLossError(path_ + ": fsync failed: " + std::strerror(errno));
    if (::close(fd_) != 0 && s.ok()) s = DataLossError(path_ + ": close failed: " + std::strerror(errno));
    fd_ = -1;
  }
  if (s.ok() && !tmp_path_.empty()) {
    if (::rename(tmp_path_.c_str(), path_.c_str()) != 0) {
      s = DataLossError(path_ + ": cannot rename the finished output into place: " + std::strerror(errno));
    } else {
      tmp_path_.clear();
    }
  }
  if (!s.ok()) {
    error_ = s;
    Abandon();
  }
  done_ = true;
  return s;
}

void OutputFile::Abandon() {
  if (gz_ != nullptr) {
    gzclose(static_cast<gzFile>(gz_));
    gz_ = nullptr;
  }
  if (fd_ >= 0 && path_ != "-") ::close(fd_);
  fd_ = -1;
  if (!tmp_path_.empty()) {
    ::unlink(tmp_path_.c_str());
    tmp_path_.clear();
  }
  buf_.clear();
  done_ = true;
  if (error_.ok()) error_ = DataLossError(Shown(path_) + ": output abandoned");
}

}  // namespace vgyro
