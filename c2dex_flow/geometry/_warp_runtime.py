"""Quiet, lazy access to NVIDIA Warp for the geometry kernels (imported only when used)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import warp as wp


@contextlib.contextmanager
def quiet_warp() -> Iterator[None]:
    """Initialise Warp without its info messages (banner, module load times); restore after."""
    previous = wp.config.log_level
    wp.config.log_level = max(previous, wp.LOG_WARNING)
    try:
        wp.init()
        yield
    finally:
        wp.config.log_level = previous
