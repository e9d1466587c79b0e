// python/src/model_py.h: pieces of the Model binding used by other binding files.
#ifndef VGYRO_PYTHON_MODEL_PY_H_
#define VGYRO_PYTHON_MODEL_PY_H_

#include "common.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro::python {

// The model's fit block as a dict (keys as ModelFitInfo's fields).
py::dict FitInfoDict(const ModelFitInfo& fit);

}  // namespace vgyro::python

#endif  // VGYRO_PYTHON_MODEL_PY_H_
