#include "vgyro/core/atomic_text_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <cstdint>
#include <filesystem>

namespace vgyro {

Status WriteTextFileAtomically(const std::string& path, std::string_view text) {
  if (path.empty()) return InvalidArgumentError("empty output file name");
  struct stat st;
  if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) {
    return InvalidArgumentError(path + ": is a directory, not an output file");
  }
  const std::filesystem::path p(path);
  // The pid and the address of `text` make the name distinct between processes and concurrent calls.
  const std::string tmp = (p.parent_path() / ("." + p.filename().string() + ".vgyro-tmp-" + std::to_string(::getpid()) +
                                              "-" + std::to_string(reinterpret_cast<std::uintptr_t>(text.data()))))
                              .string();
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return NotFoundError(path + ": cannot create the output file: " + std::strerror(errno));
  const char* q = text.data();
  std::size_t left = text.size();
  while (left > 0) {
    const ssize_t w = ::write(fd, q, left);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const int e = w < 0 ? errno : ENOSPC;
      ::close(fd);
      ::unlink(tmp.c_str());
      return DataLossError(path + ": write failed: " + std::strerror(e));
    }
    q += w;
    left -= static_cast<std::size_t>(w);
  }
  if (::close(fd) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    return DataLossError(path + ": close failed: " + std::strerror(e));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    return DataLossError(path + ": rename of the finished file failed: " + std::strerror(e));
  }
  return OkStatus();
}

}  // namespace vgyro
