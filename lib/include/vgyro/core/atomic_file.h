// vgyro/core/atomic_file.h: whole-file writes that never leave a torn file under the final name, and the
// same-file test used to refuse an output on an input. Plain POSIX, no compression (the streaming,
// optionally gzip-compressed writer is vgyro/core/output_file.h, in vgyro::io).
//
// WriteFileAtomically writes `text` to a temporary file in the folder of `path`
// (".<name>.vgyro-tmp-<pid>-<n>"), checks every write, optionally fsyncs, closes and renames it onto
// `path`; on any error the temporary file is removed and `path` is left as it was. "-" is stdout.
// Errors: kNotFound (cannot open for writing), kDataLoss (write, fsync, close or rename failed).
//
// Example:
//   VGYRO_RETURN_IF_ERROR(vgyro::WriteFileAtomically("model.json", text));
#ifndef VGYRO_CORE_ATOMIC_FILE_H_
#define VGYRO_CORE_ATOMIC_FILE_H_

#include <string>
#include <string_view>

#include "vgyro/core/status.h"

namespace vgyro {

Status WriteFileAtomically(const std::string& path, std::string_view text, bool fsync = false);

// A fresh temporary file name in the folder of `path` (distinct per process and call).
std::string TemporaryPathFor(const std::string& path);

// True when the two paths name the same file: the same device and inode for files that exist, else the
// same normalized absolute path. "-" equals only "-".
bool SameFile(const std::string& a, const std::string& b);

}  // namespace vgyro

#endif  // VGYRO_CORE_ATOMIC_FILE_H_
