// vgyro/core/atomic_text_file.h: a small text file (a model, a sidecar) written so that it never appears
// torn under its final name, without the zlib dependency of vgyro/core/output_file.h (vgyro::io).
//
// The text goes to a temporary file in the same folder, every write is checked, the file is closed and
// renamed onto `path` (one atomic rename(2)); on any error the temporary file is removed and a previous
// file under `path` is left as it was. Errors: kNotFound (cannot create the file), kDataLoss (a write,
// close or rename failed: disk full, file size limit).
#ifndef VGYRO_CORE_ATOMIC_TEXT_FILE_H_
#define VGYRO_CORE_ATOMIC_TEXT_FILE_H_

#include <string>
#include <string_view>

#include "vgyro/core/status.h"

namespace vgyro {

Status WriteTextFileAtomically(const std::string& path, std::string_view text);

}  // namespace vgyro

#endif  // VGYRO_CORE_ATOMIC_TEXT_FILE_H_
