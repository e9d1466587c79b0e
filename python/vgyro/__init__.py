"""vgyro: a virtual gyro from an array of gyros on one axis (Vaccaro & Zaki, Sensors 2017).

numpy in, numpy out, SI units everywhere (rates rad/s, time s, PSDs rad^2/s and rad^2/s^3). A record
is an N x g array, one epoch per row; a C-contiguous float64 array is used by the C++ core in place.

    import vgyro
    rec = vgyro.read_record("run.csv")                       # rec.rates_rad_s (N x g), rec.t_s, rec.names
    a = vgyro.allan(rec.rates_rad_s, rec.sample_period_s)    # a.tau_s, a.adev_rad_s, a.edf, bounds
    cal = vgyro.calibrate(rec.rates_rad_s, rec.sample_period_s)   # cal.model, cal.Q_stderr_rad2_per_s3, cal.notes
    f = vgyro.Fuser(cal.model, kind="olc")
    out = f.update_batch(rec.rates_rad_s)                    # out.rate_rad_s (N)

Errors are vgyro.Error subclasses carrying the library's message: InvalidArgumentError (a ValueError),
OutOfRangeError (a ValueError: record too short), FailedPreconditionError (the data cannot support the
result), NotFoundError (a FileNotFoundError), DataLossError (an OSError). See docs/python.md.
"""

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from ._vgyro import (  # noqa: F401  (re-exported API)
    AllanResult,
    Calibration,
    DataLossError,
    Error,
    FailedPreconditionError,
    FusedBatch,
    Fuser,
    InternalError,
    InvalidArgumentError,
    Model,
    NotFoundError,
    OutOfRangeError,
    allan,
    calibrate,
    simulate,
    to_kalibr,
)
from ._vgyro import _read_record, _write_record

# INTERFACES.md's names for the Allan arrays (the same arrays as the unit-carrying names).
AllanResult.avar = property(lambda self: self.avar_rad2_per_s2,
                            doc="Allan variance, K x g, (rad/s)^2: the same as avar_rad2_per_s2")
AllanResult.adev = property(lambda self: self.adev_rad_s, doc="Allan deviation, K x g, rad/s: the same as adev_rad_s")

__all__ = [
    "AllanResult", "Calibration", "DataLossError", "Error", "FailedPreconditionError", "FusedBatch", "Fuser",
    "InternalError", "InvalidArgumentError", "Model", "NotFoundError", "OutOfRangeError", "Record",
    "allan", "calibrate", "read_record", "simulate", "to_kalibr", "write_record",
]


@dataclass
class Record:
    """An array record read by read_record.

    rates_rad_s: N x g float64, rad/s (None for angle input: see angles_rad)
    angles_rad: N x g float64, rad, for input="angle" (integrated rate), else None
    t_s: N epoch times in s when the file has a time column, else None
    names: the g gyro names (column headers)
    sample_period_s: T in s (from the sample rate option, the sidecar, or the time column)
    timing: what the reader found about the timing (gaps, jitter, missing samples; 'summary' is one line)
    """

    rates_rad_s: Optional[np.ndarray]
    t_s: Optional[np.ndarray]
    names: List[str]
    sample_period_s: float
    input: str = "rate"
    angles_rad: Optional[np.ndarray] = None
    timing: dict = field(default_factory=dict)

    @property
    def num_gyros(self) -> int:
        a = self.rates_rad_s if self.rates_rad_s is not None else self.angles_rad
        return a.shape[1]


def read_record(path, sample_rate_hz=0.0, rate_unit="rad/s", input="rate", columns=(), allow_missing=False):
    """Reads a whole record (CSV or binary + JSON sidecar, optionally .gz) into memory.

    path: the file (str or os.PathLike). sample_rate_hz: Hz, required when the file has no time column and
    no sidecar (0 = not given). rate_unit: "rad/s" | "deg/s" | "deg/h", the unit of the gyro columns (values
    are returned in rad/s). input: "rate" | "angle". columns: gyro columns to keep, by name.
    allow_missing: NaN / empty cells are missing samples (returned as NaN, counted in timing['missing_samples']).
    Returns a vgyro.Record. Errors name the file and line (vgyro.InvalidArgumentError, NotFoundError, ...).
    The file is read with the GIL released.
    """
    d = _read_record(str(path), sample_rate_hz, rate_unit, input, list(columns), allow_missing)
    return Record(rates_rad_s=d.get("rates_rad_s"), angles_rad=d.get("angles_rad"), t_s=d["t_s"],
                  names=list(d["names"]), sample_period_s=d["sample_period_s"], input=d["input"],
                  timing=dict(d["timing"]))


def write_record(path, rates_rad_s, sample_period_s, names=(), t_s=None, precision=17):
    """Writes an N x g record: CSV (with a t_s column: t_s if given, else k T) or binary for a .bin /
    .bin.gz name (plus the JSON sidecar path + '.json'); gzip for a .gz name. rates_rad_s in rad/s,
    sample_period_s in s, precision: CSV significant digits (17: exact round trip)."""
    _write_record(str(path), rates_rad_s, sample_period_s, list(names), t_s, precision)
