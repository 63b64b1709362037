"""The planners are deterministic by seed: counted budgets, OMPL reseeded per call.

A plan that needs the Cartesian RRT*s (scene 21 of the tabletop set: the shortcut and the
joint lines to the goal postures all collide) must come out bit-identical in another
process whose interpreter is kept busy by a thread burning CPU (a wall-time budget would
give that process fewer RRT* iterations), and in this process after other plans.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import pytest

from pps_bt.planning import MultiPointConfig, MultiPointPlanner, tabletop_scene
from pps_bt.planning.workspace import estimate_workspace

NEEDS_SEARCH = 21  # a scene the shortcut cannot plan (checked below)

_CHILD = """
import hashlib, sys, threading, time
from pps_bt.planning import MultiPointConfig, MultiPointPlanner, tabletop_scene
from pps_bt.planning.workspace import estimate_workspace

stop = False
def burn():
    x = 0
    while not stop:
        x += 1
threading.Thread(target=burn, daemon=True).start()
time.sleep(0.05)
ws = estimate_workspace()
for real in (True, False):
    plan = MultiPointPlanner(ws, MultiPointConfig(real_arm=real), seed=7).plan(
        tabletop_scene(int(sys.argv[1])))
    h = hashlib.sha256()
    for arr in (plan.hand_m, plan.mp_m, plan.elbow_m, plan.q_rad):
        h.update(arr.tobytes())
    print(plan.status.name, plan.modular_calls, plan.wall_capped, h.hexdigest())
stop = True
"""


def _digest(plan) -> str:
    h = hashlib.sha256()
    for arr in (plan.hand_m, plan.mp_m, plan.elbow_m, plan.q_rad):
        h.update(arr.tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def ws():
    return estimate_workspace()


def test_same_seed_gives_identical_plans_in_another_loaded_process(ws):
    here = []
    for real in (True, False):
        plan = MultiPointPlanner(ws, MultiPointConfig(real_arm=real), seed=7).plan(
            tabletop_scene(NEEDS_SEARCH))
        assert plan.success and plan.modular_calls > 0  # the RRT*s ran
        here.append(f"{plan.status.name} {plan.modular_calls} False {_digest(plan)}")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _CHILD, str(NEEDS_SEARCH)], capture_output=True,
                         text=True, timeout=300, env=env, check=True).stdout.split("\n")
    assert [line for line in out if line] == here


def test_a_plan_does_not_depend_on_what_was_planned_before(ws):
    planner = MultiPointPlanner(ws, MultiPointConfig(real_arm=False), seed=3)
    first = planner.plan(tabletop_scene(NEEDS_SEARCH))
    planner.plan(tabletop_scene(59))  # draws from OMPL's and the planner's generators
    again = planner.plan(tabletop_scene(NEEDS_SEARCH))
    assert first.success and _digest(again) == _digest(first)
    other = MultiPointPlanner(ws, MultiPointConfig(real_arm=False), seed=4).plan(
        tabletop_scene(NEEDS_SEARCH))
    assert other.success and _digest(other) != _digest(first)  # the seed is used
