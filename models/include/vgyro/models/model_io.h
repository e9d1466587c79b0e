// vgyro/models/model_io.h: the `vgyro-model` JSON file (INTERFACES.md), read and written.
//
// Keys: "format": "vgyro-model", "version": 1, "sample_period_s", "gyros",
// "R_rad2_per_s" and "Q_rad2_per_s3" (g x g, arrays of rows), optional "fit" and "terms".
// The writer also adds informative keys, every one with its unit in the name (per-sample
// variances, datasheet ARW / RRW per gyro); the reader ignores them.
//
// Example:
//   auto model = vgyro::LoadModel("array.json");       // kNotFound, kInvalidArgument ("FILE: key ...")
//   VGYRO_RETURN_IF_ERROR(vgyro::SaveModel(*model, "copy.json"));
#ifndef VGYRO_MODELS_MODEL_IO_H_
#define VGYRO_MODELS_MODEL_IO_H_

#include <cstddef>
#include <string>

#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {

struct ModelReadOptions {
  // Accept a model whose Q or R is not PSD (e.g. the paper's Algorithm 2 output), flagged by is_psd().
  // R must be PSD even then, and every diagonal entry of R and Q (a variance) must be >= 0.
  bool allow_non_psd = false;
  // Limits checked before allocating: the number of gyros (rows of R and Q) and the file size.
  int max_gyros = 1024;
  std::size_t max_file_bytes = std::size_t{64} << 20;  // 64 MiB
};

// `source` names the text in error messages (a file name).
StatusOr<ArrayNoiseModel> ModelFromJson(const std::string& text, const std::string& source = "<model>",
                                        const ModelReadOptions& options = {});
std::string ModelToJson(const ArrayNoiseModel& model);
// Path "-" is stdin / stdout.
StatusOr<ArrayNoiseModel> LoadModel(const std::string& path, const ModelReadOptions& options = {});
Status SaveModel(const ArrayNoiseModel& model, const std::string& path);

}  // namespace vgyro

#endif  // VGYRO_MODELS_MODEL_IO_H_
