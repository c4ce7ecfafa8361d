"""US Standard Atmosphere 1976 as compiled kernels: the shipped table and its lookup (ROS-free).

The table (cubic Hermite cells of ln ρ and a, built once from ambiance by
:mod:`hsv_plant.atmosphere`, docs/model.md "Atmosphere") is a constant of the model: the kernels
read it as module constants that numba freezes into the compiled code, so no array travels
through the call chain of the plant's step (:mod:`hsv_plant.kernels`). Its SHA-256 is written
here, so that a rebuilt table changes this file and with it numba's cache key of these kernels.
"""
from __future__ import annotations

import hashlib
import io
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hsv_msgs_py.kernels import njit


class AtmosphereTable(NamedTuple):
    """US76 as cubic Hermite cells of ln ρ and a on a per-layer uniform grid (see
    :mod:`hsv_plant.atmosphere`). ``coef`` rows: ln ρ c0..c3, then a c0..c3, per cell."""

    h_lo_m: float
    h_hi_m: float
    starts_m: np.ndarray          # layer (segment) start altitudes
    inv_steps_per_m: np.ndarray   # cells per metre in each segment
    last_cells: np.ndarray        # int64: last cell index within each segment
    offsets: np.ndarray           # int64: first cell of each segment in ``coef``
    coef: np.ndarray              # (8, n_cells)


ATMOSPHERE_TABLE_FILE = Path(__file__).resolve().parent / 'data' / 'us76_table.npz'
ATMOSPHERE_TABLE_SHA256 = '24d939a70bbafd68eb5b304862f49cade1c28219a07b8a59b11fbd8657fc7658'


def load_atmosphere_table(path: Path = ATMOSPHERE_TABLE_FILE,
                          expect_sha256: str | None = ATMOSPHERE_TABLE_SHA256) -> AtmosphereTable:
    """The shipped table; raises RuntimeError if the file is not the one this module expects."""
    data = path.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if expect_sha256 is not None and digest != expect_sha256:
        raise RuntimeError(f'{path} has SHA-256 {digest}, but hsv_plant.atmosphere_kernels expects '
                           f'{expect_sha256}: update ATMOSPHERE_TABLE_SHA256 after rebuilding '
                           'the table (python -m hsv_plant.atmosphere --write)')
    with np.load(io.BytesIO(data)) as npz:
        values = []
        for name in AtmosphereTable._fields:
            arr = npz[name]
            values.append(float(arr) if arr.ndim == 0 else
                          np.array(arr, dtype=arr.dtype, order='C', copy=True))
    return AtmosphereTable(*values)


_ATM = load_atmosphere_table()
ATM_H_LO_M = _ATM.h_lo_m
ATM_H_HI_M = _ATM.h_hi_m
_ATM_STARTS = _ATM.starts_m
_ATM_INV_STEPS = _ATM.inv_steps_per_m
_ATM_LAST_CELLS = _ATM.last_cells
_ATM_OFFSETS = _ATM.offsets
_ATM_COEF = _ATM.coef
_ATM_SEGMENTS = _ATM_STARTS.shape[0]


@njit
def _atmosphere_cell(h_m):
    """(cell index j, local coordinate s ∈ [0, 1]) of altitude h inside the table."""
    seg = 0
    while seg + 1 < _ATM_SEGMENTS and _ATM_STARTS[seg + 1] <= h_m:
        seg += 1
    u = (h_m - _ATM_STARTS[seg]) * _ATM_INV_STEPS[seg]
    i = int(u)
    if i > _ATM_LAST_CELLS[seg]:
        i = _ATM_LAST_CELLS[seg]
    return _ATM_OFFSETS[seg] + i, u - i


@njit
def altitude_in_table(h_m):
    """True if h [m] lies inside the table (False for NaN)."""
    return ATM_H_LO_M <= h_m <= ATM_H_HI_M


@njit
def density_kgpm3(h_m):
    """ρ(h) [kg/m³] of US76; h must be inside the table (:func:`altitude_in_table`)."""
    j, s = _atmosphere_cell(h_m)
    c = _ATM_COEF
    return math.exp(c[0, j] + s * (c[1, j] + s * (c[2, j] + s * c[3, j])))


@njit
def density_and_speed_of_sound(h_m):
    """(ρ [kg/m³], a [m/s]) of US76 with one table lookup; h must be inside the table."""
    j, s = _atmosphere_cell(h_m)
    c = _ATM_COEF
    return (math.exp(c[0, j] + s * (c[1, j] + s * (c[2, j] + s * c[3, j]))),
            c[4, j] + s * (c[5, j] + s * (c[6, j] + s * c[7, j])))
