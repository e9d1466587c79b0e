// Kept for compatibility: the Allan statistics moved to the vgyro::allan layer; include vgyro/allan/allan.h.
#include "vgyro/allan/allan.h"  // IWYU pragma: export
