// lib/src/record_readers.h (internal): the two record readers behind RecordReader::Open (record_io.h):
// the CSV reader (csv_reader.cc) and the binary reader with its JSON sidecar (binary_reader.cc).
#ifndef VGYRO_LIB_SRC_RECORD_READERS_H_
#define VGYRO_LIB_SRC_RECORD_READERS_H_

#include <memory>
#include <string>

#include "vgyro/core/record_io.h"
#include "vgyro/core/status.h"

namespace vgyro::record_internal {

// Text records: header, time column, read-ahead rows for the sample period, then row by row.
StatusOr<std::unique_ptr<RecordReader>> OpenCsvReader(const std::string& path, const ReadOptions& options);

// Binary records: float64 epochs described by the sidecar at sidecar_path.
StatusOr<std::unique_ptr<RecordReader>> OpenBinaryReader(const std::string& path, const std::string& sidecar_path,
                                                         const ReadOptions& options);

}  // namespace vgyro::record_internal

#endif  // VGYRO_LIB_SRC_RECORD_READERS_H_
