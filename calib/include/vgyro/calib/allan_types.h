// Kept for compatibility: the Allan types moved to the vgyro::allan layer; include vgyro/allan/allan_types.h.
#include "vgyro/allan/allan_types.h"  // IWYU pragma: export
