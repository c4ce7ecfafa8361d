"""US Standard Atmosphere 1976: ρ(h) and a(h) for the paper's eq. (2), fast scalar lookups.

Source: the ``ambiance`` package (ICAO 1993 standard atmosphere, identical to US76 below 80 km),
valid for geometric altitude −5004 m to 81 020 m. ``ambiance`` builds layer masks on every call
(tens of µs), so it is tabulated once at import: one uniform grid per atmospheric layer (nodes
fall on the layer boundaries, where the temperature gradient jumps), node values and slopes from
``ambiance``, and a cubic Hermite interpolant of ln ρ and of a between nodes (C¹ inside a layer,
C⁰ across a boundary, like the atmosphere itself). A lookup is pure Python on floats (~1 µs).
Against ``ambiance`` at random altitudes the relative error is below 2e-10 for ρ and 2e-11 for a
(see the tests). Note: ``ambiance`` chains the ICAO table's rounded layer-base pressures, so it
sits about 5e-6 (relative) below an exactly chained US76 (the note's check values).
"""
from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np
from ambiance import Atmosphere
from ambiance.ambiance import CONST as _AMBIANCE_CONST

__all__ = ['AtmosphereRangeError', 'density_kgpm3', 'speed_of_sound_mps',
           'density_and_speed_of_sound', 'ALTITUDE_RANGE_M']

ALTITUDE_RANGE_M = (float(_AMBIANCE_CONST.h_min), float(_AMBIANCE_CONST.h_max))
_GRID_STEP_M = 50.0          # target node spacing (error ~2e-10, set by ambiance, not by this)
_SLOPE_STEP_M = 0.05         # finite-difference step for node slopes (truncation ~1e-15)
_INWARD_M = 1e-6             # segment end nodes are sampled this far inside their own layer


class AtmosphereRangeError(ValueError):
    """Altitude outside the tabulated US Standard Atmosphere 1976 range (one-line message)."""


def _layer_boundaries_m() -> list[float]:
    """Geometric altitudes of the layer bases (geopotential H_b -> h = r H / (r - H))."""
    r = _AMBIANCE_CONST.r
    lo, hi = ALTITUDE_RANGE_M
    out = [lo]
    for layer in _AMBIANCE_CONST.LAYER_SPEC_PROP:
        h = r * layer[0] / (r - layer[0])
        if lo < h < hi:
            out.append(h)
    out.append(hi)
    return out


def _hermite_cells(h: np.ndarray, y: np.ndarray, dy: np.ndarray) -> list[np.ndarray]:
    """Cubic coefficients c0..c3 in the local coordinate s ∈ [0, 1] of each cell."""
    dx = np.diff(h)
    y0, y1 = y[:-1], y[1:]
    m0, m1 = dy[:-1] * dx, dy[1:] * dx
    return [y0, m0, 3.0 * (y1 - y0) - 2.0 * m0 - m1, 2.0 * (y0 - y1) + m0 + m1]


def _quantities(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    atm = Atmosphere(h)
    return np.log(atm.density), atm.speed_of_sound


def _build_table():
    bounds = _layer_boundaries_m()
    starts, inv_steps, last_cells, offsets = [], [], [], []
    columns: list[list[np.ndarray]] = [[] for _ in range(8)]
    offset = 0
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        n = max(1, math.ceil((hi - lo) / _GRID_STEP_M))
        nodes = np.linspace(lo, hi, n + 1)
        sample_at = nodes.copy()
        sample_at[0] += _INWARD_M
        sample_at[-1] -= _INWARD_M
        ln_rho, a = _quantities(sample_at)
        # Slopes: central differences, one-sided (second order) at the ends of the layer.
        e = _SLOPE_STEP_M
        ln_p, a_p = _quantities(np.minimum(sample_at + e, hi - _INWARD_M))
        ln_m, a_m = _quantities(np.maximum(sample_at - e, lo + _INWARD_M))
        d_ln, d_a = (ln_p - ln_m) / (2 * e), (a_p - a_m) / (2 * e)
        for k, sign in ((0, 1.0), (-1, -1.0)):
            x0 = sample_at[k]
            (l1, a1), (l2, a2) = (_quantities(np.array([x0 + sign * e])),
                                  _quantities(np.array([x0 + 2 * sign * e])))
            d_ln[k] = sign * (-3 * ln_rho[k] + 4 * l1[0] - l2[0]) / (2 * e)
            d_a[k] = sign * (-3 * a[k] + 4 * a1[0] - a2[0]) / (2 * e)
        for col, arr in zip(columns, _hermite_cells(nodes, ln_rho, d_ln)
                            + _hermite_cells(nodes, a, d_a)):
            col.append(arr)
        starts.append(float(lo))
        inv_steps.append(n / (hi - lo))
        last_cells.append(n - 1)
        offsets.append(offset)
        offset += n
    flat = [np.concatenate(col).tolist() for col in columns]
    return starts, inv_steps, last_cells, offsets, flat


(_STARTS, _INV_STEPS, _LAST_CELLS, _OFFSETS,
 (_R0, _R1, _R2, _R3, _A0, _A1, _A2, _A3)) = _build_table()
_H_LO, _H_HI = ALTITUDE_RANGE_M


def _range_error(h_m: float) -> AtmosphereRangeError:
    return AtmosphereRangeError(
        f'altitude {h_m!r} m is outside the US Standard Atmosphere 1976 table '
        f'[{_H_LO:g}, {_H_HI:g}] m')


# The three lookups below repeat the few lines of cell location on purpose: a shared helper
# costs a call and a tuple per lookup on the plant's hot path (4 lookups per RK4 step).

def density_kgpm3(h_m: float) -> float:
    """Air density ρ(h) [kg/m^3] at geometric altitude h [m] (US76 / ICAO 1993)."""
    if not _H_LO <= h_m <= _H_HI:          # also rejects NaN
        raise _range_error(h_m)
    seg = bisect_right(_STARTS, h_m) - 1
    u = (h_m - _STARTS[seg]) * _INV_STEPS[seg]
    i = int(u)
    if i > _LAST_CELLS[seg]:
        i = _LAST_CELLS[seg]
    s = u - i
    j = _OFFSETS[seg] + i
    return math.exp(_R0[j] + s * (_R1[j] + s * (_R2[j] + s * _R3[j])))


def speed_of_sound_mps(h_m: float) -> float:
    """Speed of sound a(h) [m/s] at geometric altitude h [m] (US76 / ICAO 1993)."""
    if not _H_LO <= h_m <= _H_HI:
        raise _range_error(h_m)
    seg = bisect_right(_STARTS, h_m) - 1
    u = (h_m - _STARTS[seg]) * _INV_STEPS[seg]
    i = int(u)
    if i > _LAST_CELLS[seg]:
        i = _LAST_CELLS[seg]
    s = u - i
    j = _OFFSETS[seg] + i
    return _A0[j] + s * (_A1[j] + s * (_A2[j] + s * _A3[j]))


def density_and_speed_of_sound(h_m: float) -> tuple[float, float]:
    """(ρ [kg/m^3], a [m/s]) with one table lookup."""
    if not _H_LO <= h_m <= _H_HI:
        raise _range_error(h_m)
    seg = bisect_right(_STARTS, h_m) - 1
    u = (h_m - _STARTS[seg]) * _INV_STEPS[seg]
    i = int(u)
    if i > _LAST_CELLS[seg]:
        i = _LAST_CELLS[seg]
    s = u - i
    j = _OFFSETS[seg] + i
    return (math.exp(_R0[j] + s * (_R1[j] + s * (_R2[j] + s * _R3[j]))),
            _A0[j] + s * (_A1[j] + s * (_A2[j] + s * _A3[j])))
