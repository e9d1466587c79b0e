// tools/column_match.h: `vgyro fuse` and `vgyro compare` against a model: which record columns are the
// model's gyros, and whether the record's white-noise level is the model's (docs/segments.md).
//
// Matching (--match name, the default): the record's columns named like the model's gyros, in the model's order
// (a --columns list naming them in another order is reordered). A record missing some of them is an error that
// names them and the options (--columns, --match position). --match position: the old behaviour, the selected
// (or all) columns in their order.
//
// Noise check: pairwise differences y_i - y_j cancel the common rate (motion) and the first difference cancels
// bias and most of the random walk, so var(diff(y_i - y_j)) / 2 estimates R_ii + R_jj - 2 R_ij per sample (the
// model's prediction). The median over adjacent pairs of sqrt(measured / predicted) more than 10x off is an error
// naming the likely unit mistake (57.3x: deg/s read as rad/s; 3600x: deg/s vs deg/h; ...).
#ifndef VGYRO_TOOLS_COLUMN_MATCH_H_
#define VGYRO_TOOLS_COLUMN_MATCH_H_

#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/record_io.h"
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro::tools {

// Sets options->columns for the model (match "name" or "position"). `path` is probed for its column names
// (not for "-": then the model's names are requested and a missing one is reported by name).
Status MatchColumnsToModel(const std::string& path, const ArrayNoiseModel& model, const std::string& match,
                           ReadOptions* options);

// samples: g x n rate samples (rad/s; NaN = missing, skipped). OK when g < 2 or fewer than 100 epochs.
// kInvalidArgument naming the factor and the likely unit mistake when more than 10x off.
Status CheckNoiseLevel(const Eigen::Ref<const Eigen::MatrixXd>& samples, const ArrayNoiseModel& model,
                       const std::string& what);

// CheckNoiseLevel on the first 65536 epochs of the record at `path` read with `options` (rate input, the
// model's gyro order), before any output is written. OK for "-" (standard input cannot be read twice);
// the reader's errors are returned.
Status CheckRecordNoiseLevel(const std::string& path, const ReadOptions& options, const ArrayNoiseModel& model);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_COLUMN_MATCH_H_
