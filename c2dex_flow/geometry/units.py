"""Mesh units: resolve a user scale, or warn when a mesh looks like centimetres or millimetres."""

from __future__ import annotations

import math
import warnings

import numpy as np

UNIT_SCALES: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Scale factors that turn a length in the named unit into metres."""

MAX_METRIC_DIAGONAL = 2.0
"""A bounding-box diagonal above this (in file units) is not a hand-held object in metres."""

_TYPICAL_DIAGONAL_M = 0.15  # a YCB-sized object, used to choose between cm and mm


def resolve_scale(scale: float | str | None) -> float | None:
    """Turn ``scale`` (a factor, or a unit name ``"m"``, ``"cm"``, ``"mm"``) into a factor."""
    if scale is None:
        return None
    if isinstance(scale, str):
        try:
            return UNIT_SCALES[scale.strip().lower()]
        except KeyError:
            names = ", ".join(UNIT_SCALES)
            raise ValueError(f"unknown unit {scale!r}; use a number or one of {names}") from None
    value = float(scale)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"scale must be a positive finite number, got {scale!r}")
    return value


def guess_unit(diagonal: float) -> str:
    """The unit ("m", "cm" or "mm") that makes a bounding-box diagonal most object-like."""
    if diagonal <= MAX_METRIC_DIAGONAL:
        return "m"
    # pick the unit whose metric diagonal is closest (in log scale) to a typical object's
    best = min(
        ("cm", "mm"), key=lambda u: abs(math.log(diagonal * UNIT_SCALES[u] / _TYPICAL_DIAGONAL_M))
    )
    return best


def check_units(vertices: np.ndarray, name: str) -> None:
    """Warn (``warnings.warn``) when unscaled vertices look like centimetres or millimetres."""
    if len(vertices) == 0:
        return
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    unit = guess_unit(diagonal)
    if unit != "m":
        warnings.warn(
            f"{name}: bounding-box diagonal is {diagonal:.4g} units, too large for metres; "
            f"the mesh is likely in {unit}: pass scale={UNIT_SCALES[unit]} (or scale='{unit}')",
            UserWarning,
            stacklevel=3,
        )
