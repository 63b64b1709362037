"""``pps-bt doctor``: is everything pps-bt needs installed and working here?

Prints the version of every named dependency, whether the iCub model loads, and which
MuJoCo rendering backend works headless (each is tried in a child process, because a
failing GL backend can abort the interpreter). Exits non-zero naming what is missing.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata as md
import os
import subprocess
import sys
from typing import Any

__all__ = ["DEPENDENCIES", "check_dependencies", "working_render_backend", "register"]

# distribution name -> import name
DEPENDENCIES: dict[str, str] = {
    "mujoco": "mujoco",
    "dm-control": "dm_control",
    "pin": "pinocchio",
    "mink": "mink",
    "qpsolvers": "qpsolvers",
    "daqp": "daqp",
    "casadi": "casadi",
    "ompl": "ompl",
    "opencv-python-headless": "cv2",
    "torch": "torch",
    "rosbags": "rosbags",
    "py-trees": "py_trees",
    "icub-models": "icub_models",
}

_RENDER_PROBE = (
    'import mujoco; m = mujoco.MjModel.from_xml_string(\'<mujoco><worldbody><geom size=".1"/>'
    "</worldbody></mujoco>'); r = mujoco.Renderer(m, 24, 32); d = mujoco.MjData(m); "
    "mujoco.mj_forward(m, d); r.update_scene(d); img = r.render(); assert img.shape == (24, 32, 3)"
)


def check_dependencies() -> dict[str, str | None]:
    """``distribution -> version`` for every dependency, ``None`` where it does not import."""
    out: dict[str, str | None] = {}
    for dist, mod in DEPENDENCIES.items():
        try:
            importlib.import_module(mod)
            out[dist] = md.version(dist)
        except Exception:  # noqa: BLE001 - any import failure means "missing" here
            out[dist] = None
    return out


def working_render_backend(candidates: tuple[str, ...] = ("egl", "osmesa", "glfw")) -> str | None:
    """The first ``MUJOCO_GL`` backend that renders a frame in a child process, or None."""
    for backend in candidates:
        env = dict(
            os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend if backend != "glfw" else ""
        )
        try:
            proc = subprocess.run(
                [sys.executable, "-c", _RENDER_PROBE], env=env, capture_output=True, timeout=60
            )
        except subprocess.TimeoutExpired:
            continue
        if proc.returncode == 0:
            return backend
    return None


def _run(args: argparse.Namespace) -> int:
    problems: list[str] = []
    report: dict[str, Any] = {"python": sys.version.split()[0]}
    for dist, version in check_dependencies().items():
        report[dist] = version or "MISSING"
        if version is None:
            problems.append(f"{dist} does not import: run `pip install {dist}` (or `make env`)")
    try:
        from pps_bt.robot import robot_spec, urdf_path

        robot_spec().compile()
        report["icub model"] = str(urdf_path())
    except Exception as exc:  # noqa: BLE001
        problems.append(f"the iCub model does not load: {exc}")
        report["icub model"] = "BROKEN"
    backend = working_render_backend()
    report["render backend"] = backend or "NONE"
    if backend is None:
        problems.append(
            "no MuJoCo rendering backend works headless: install Mesa EGL "
            "(`apt-get install libegl1 libegl-mesa0 libgl1 libgbm1`, or `make sysdeps`)"
        )
    width = max(len(k) for k in report)
    for key, value in report.items():
        print(f"{key:<{width}}  {value}")
    for problem in problems:
        print(f"MISSING: {problem}", file=sys.stderr)
    return 1 if problems else 0


def register(sub: Any) -> None:
    """Add the ``doctor`` subcommand."""
    p = sub.add_parser("doctor", help="check dependencies, the iCub model and headless rendering")
    p.set_defaults(func=_run)
