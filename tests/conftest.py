"""Shared fixtures: models are built once per test session."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ.setdefault("MPLBACKEND", "Agg")


import pytest  # noqa: E402

from pps_bt.pps import PeripersonalSpace  # noqa: E402


@pytest.fixture(scope="session")
def pps() -> PeripersonalSpace:
    """One peripersonal space (default receptive fields, compiled kernels warmed up) for
    the whole run; it is read-only, so tests can share it."""
    return PeripersonalSpace()
