// vgyro/models/array_geometry_io.h: the `vgyro-array` JSON file (docs/array_description.md).
//
//   {"format": "vgyro-array", "version": 1,
//    "imus": [{"name": "imu1", "columns": ["imu1_x", "imu1_y", "imu1_z"],
//              one of "rotation": [[..],[..],[..]] | "axes": ["-y", "-x", "-z"] | "rpy_deg": [r, p, y]}],
//    "gyros": [{"column": "g0", "axis": [hx, hy, hz]}],        // free (skewed) single-axis gyros
//    "single_axis": {"columns": ["g0", "g1"], "signs": [1, -1]}} // the paper's rank-1 array (alone)
// Errors name the source and the key, e.g. "board.json: imus[2].rotation: not orthonormal (...)".
//
// Example:
//   auto geo = vgyro::LoadArrayGeometry("board.json");
//   VGYRO_RETURN_IF_ERROR(vgyro::CheckColumnsAccountedFor(*geo, reader.gyro_names(), "board.json"));
#ifndef VGYRO_MODELS_ARRAY_GEOMETRY_IO_H_
#define VGYRO_MODELS_ARRAY_GEOMETRY_IO_H_

#include <string>

#include "vgyro/core/status.h"
#include "vgyro/models/array_geometry.h"

namespace vgyro {

StatusOr<ArrayGeometry> ArrayGeometryFromJson(const std::string& text, const std::string& source = "<array>");
// Writes every gyro as a free axis plus the IMU blocks as "rotation" (round-trips through the reader).
std::string ArrayGeometryToJson(const ArrayGeometry& geometry);
// kNotFound when the file cannot be opened.
StatusOr<ArrayGeometry> LoadArrayGeometry(const std::string& path);

}  // namespace vgyro

#endif  // VGYRO_MODELS_ARRAY_GEOMETRY_IO_H_
