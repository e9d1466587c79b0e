// WriteFileAtomically, TemporaryPathFor, SameFile (see atomic_file.h).
#include "vgyro/core/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <system_error>

namespace vgyro {

std::string TemporaryPathFor(const std::string& path) {
  static std::atomic<unsigned> counter{0};  // distinct names within one process
  const std::filesystem::path p(path);
  const std::string name = "." + p.filename().string() + ".vgyro-tmp-" + std::to_string(::getpid()) + "-" +
                           std::to_string(counter.fetch_add(1));
  return (p.parent_path() / name).string();
}

Status WriteFileAtomically(const std::string& path, std::string_view text, bool fsync) {
  const bool to_stdout = path == "-";
  const std::string shown = to_stdout ? "<stdout>" : path;
  std::string tmp;
  int fd = 1;
  if (!to_stdout) {
    if (path.empty()) return InvalidArgumentError("empty output file name");
    struct stat st;
    if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) {
      return InvalidArgumentError(path + ": is a directory, not an output file");
    }
    tmp = TemporaryPathFor(path);
    fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0) {
      const int e = errno;
      return NotFoundError(path + ": cannot open for writing: " + std::strerror(e));
    }
  }
  Status s;
  const char* p = text.data();
  size_t left = text.size();
  while (left > 0) {
    const ssize_t w = ::write(fd, p, left);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      s = DataLossError(shown + ": write failed: " + std::strerror(w < 0 ? errno : EIO));
      break;
    }
    p += w;
    left -= static_cast<size_t>(w);
  }
  if (!to_stdout) {
    if (s.ok() && fsync && ::fsync(fd) != 0) s = DataLossError(path + ": fsync failed: " + std::strerror(errno));
    if (::close(fd) != 0 && s.ok()) s = DataLossError(path + ": close failed: " + std::strerror(errno));
    if (s.ok() && ::rename(tmp.c_str(), path.c_str()) != 0) {
      s = DataLossError(path + ": cannot rename the finished file into place: " + std::strerror(errno));
    }
    if (!s.ok()) ::unlink(tmp.c_str());
  }
  return s;
}

bool SameFile(const std::string& a, const std::string& b) {
  if (a == "-" || b == "-") return a == b;
  struct stat sa, sb;
  const bool ea = ::stat(a.c_str(), &sa) == 0, eb = ::stat(b.c_str(), &sb) == 0;
  if (ea && eb) return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
  if (ea != eb) return false;
  std::error_code ec;
  const auto na = std::filesystem::weakly_canonical(std::filesystem::absolute(a, ec), ec).lexically_normal();
  const auto nb = std::filesystem::weakly_canonical(std::filesystem::absolute(b, ec), ec).lexically_normal();
  return na == nb;
}

}  // namespace vgyro
