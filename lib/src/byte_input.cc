// ByteInput (see byte_input.h): read(2) on the descriptor, zlib's inflate for gzip members.
#include "byte_input.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

namespace vgyro::internal {
namespace {

constexpr std::size_t kInBytes = std::size_t{1} << 18;

std::string Display(const std::string& path) { return path == "-" ? "<stdin>" : path; }

}  // namespace

StatusOr<std::unique_ptr<ByteInput>> ByteInput::Open(const std::string& path) {
  std::unique_ptr<ByteInput> in(new ByteInput());
  in->name_ = Display(path);
  if (path == "-") {
    in->fd_ = ::dup(0);
    if (in->fd_ < 0) return NotFoundError("<stdin>: cannot read standard input: " + std::string(std::strerror(errno)));
  } else {
    in->fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (in->fd_ < 0) {
      const int e = errno;
      return NotFoundError(path + ": cannot open: " + std::strerror(e));
    }
  }
  struct stat st;
  if (::fstat(in->fd_, &st) == 0) {
    if (S_ISDIR(st.st_mode)) return InvalidArgumentError(path + ": is a directory, not a record file");
    if (S_ISREG(st.st_mode)) in->file_size_ = static_cast<std::int64_t>(st.st_size);
  }
  in->in_.resize(kInBytes);
  return in;
}

ByteInput::~ByteInput() {
  if (z_ != nullptr) {
    inflateEnd(static_cast<z_stream*>(z_));
    delete static_cast<z_stream*>(z_);
  }
  if (fd_ >= 0) ::close(fd_);
}

StatusOr<std::size_t> ByteInput::ReadRaw(char* out, std::size_t n) {
  while (true) {
    const ssize_t got = ::read(fd_, out, n);
    if (got < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      return DataLossError(name_ + ": read failed: " + std::strerror(e));
    }
    raw_offset_ += static_cast<std::uint64_t>(got);
    return static_cast<std::size_t>(got);
  }
}

Status ByteInput::Sniff() {
  sniffed_ = true;
  // Two bytes decide; a pipe may deliver them one at a time, so read until 2 or the end.
  while (in_end_ < 2 && !raw_eof_) {
    VGYRO_ASSIGN_OR_RETURN(std::size_t got, ReadRaw(reinterpret_cast<char*>(in_.data()) + in_end_, in_.size() - in_end_));
    if (got == 0) raw_eof_ = true;
    in_end_ += got;
  }
  gzip_ = in_end_ >= 2 && in_[0] == 0x1f && in_[1] == 0x8b;
  if (gzip_) {
    auto* z = new z_stream();
    if (inflateInit2(z, 16 + MAX_WBITS) != Z_OK) {
      delete z;
      return InternalError(name_ + ": zlib could not start inflating");
    }
    z_ = z;
    member_open_ = true;
  }
  return OkStatus();
}

StatusOr<std::size_t> ByteInput::Read(char* out, std::size_t n) {
  std::size_t total = 0;
  while (total < n) {
    VGYRO_ASSIGN_OR_RETURN(std::size_t got, ReadSome(out + total, n - total));
    if (got == 0) break;
    total += got;
  }
  return total;
}

StatusOr<std::size_t> ByteInput::ReadSome(char* out, std::size_t n) {
  if (!sniffed_) VGYRO_RETURN_IF_ERROR(Sniff());
  if (n == 0) return std::size_t{0};
  if (gzip_) return Inflate(out, n, true);
  if (in_pos_ < in_end_) {
    const std::size_t k = std::min(n, in_end_ - in_pos_);
    std::memcpy(out, in_.data() + in_pos_, k);
    in_pos_ += k;
    return k;
  }
  if (raw_eof_) return std::size_t{0};
  VGYRO_ASSIGN_OR_RETURN(std::size_t got, ReadRaw(out, n));
  if (got == 0) raw_eof_ = true;
  return got;
}

StatusOr<std::size_t> ByteInput::Inflate(char* out, std::size_t n, bool some) {
  auto* z = static_cast<z_stream*>(z_);
  std::size_t total = 0;
  auto refill = [&]() -> Status {
    // Keeps the unread bytes, appends new ones.
    const std::size_t rest = in_end_ - in_pos_;
    if (in_pos_ > 0) {
      std::memmove(in_.data(), in_.data() + in_pos_, rest);
      in_pos_ = 0;
      in_end_ = rest;
    }
    VGYRO_ASSIGN_OR_RETURN(std::size_t got, ReadRaw(reinterpret_cast<char*>(in_.data()) + in_end_, in_.size() - in_end_));
    if (got == 0) raw_eof_ = true;
    in_end_ += got;
    return OkStatus();
  };
  while (total < n && !done_) {
    if (some && total > 0 && in_pos_ == in_end_) break;  // some output, and more input would mean waiting
    if (in_pos_ == in_end_ && !raw_eof_) VGYRO_RETURN_IF_ERROR(refill());
    if (!member_open_) {
      // Between members: the end, or the magic bytes of the next member; anything else is refused.
      while (in_end_ - in_pos_ < 2 && !raw_eof_) VGYRO_RETURN_IF_ERROR(refill());
      if (in_pos_ == in_end_) {
        done_ = true;
        break;
      }
      if (in_end_ - in_pos_ < 2 || in_[in_pos_] != 0x1f || in_[in_pos_ + 1] != 0x8b) {
        const std::uint64_t at = raw_offset_ - (in_end_ - in_pos_);
        return DataLossError(name_ + ": trailing data after the end of the gzip stream at byte " + std::to_string(at) +
                             " (not another gzip member): the file is corrupt or was appended to");
      }
      inflateReset(z);
      member_open_ = true;
    }
    const std::size_t avail = in_end_ - in_pos_;
    z->next_in = in_.data() + in_pos_;
    z->avail_in = static_cast<uInt>(avail);
    z->next_out = reinterpret_cast<Bytef*>(out + total);
    const std::size_t want = std::min<std::size_t>(n - total, std::size_t{1} << 30);
    z->avail_out = static_cast<uInt>(want);
    const int rc = inflate(z, Z_NO_FLUSH);
    const std::size_t consumed = avail - z->avail_in;
    const std::size_t produced = want - z->avail_out;
    in_pos_ += consumed;
    total += produced;
    if (rc == Z_STREAM_END) {
      member_open_ = false;
      continue;
    }
    if (rc == Z_OK) continue;
    if (rc == Z_BUF_ERROR && !(raw_eof_ && in_pos_ == in_end_)) continue;  // needs more input or output
    if (rc == Z_BUF_ERROR) {
      return DataLossError(name_ + ": corrupt or truncated gzip data (the stream ends inside a member)");
    }
    return DataLossError(name_ + ": corrupt or truncated gzip data (" + (z->msg != nullptr ? z->msg : "inflate error") + ")");
  }
  return total;
}

}  // namespace vgyro::internal
