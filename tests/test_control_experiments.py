"""The controller in the simulated world: a tactile push (Fig. 4.2) and the experiment CLI."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.control import ControllerConfigError
from pps_bt.control.experiments import SCENARIOS, Scenario, run_episode, run_experiment, summarise


@pytest.fixture(scope="module")
def world():
    from pps_bt.sim import World, WorldConfig

    w = World(WorldConfig(seed=0, eyes=False, props=()))
    yield w
    w.close()


def test_tactile_push_on_the_forearm_in_sim(world):
    scenario = Scenario("tactile-push", "Fig. 4.2", 3.5, 0.0, 0.0, probe=True, leave_s=3.6)
    log = run_episode(scenario, 0, world)
    t = np.array(log.t)
    touched = np.array(log.tactile_points) > 0
    assert touched.any()  # the probe's pressure reached the controller as tactile points
    first = int(np.argmax(touched))
    err = np.array(log.hand_error_m)
    assert err[:first].max() < 0.01  # holding the target before the touch
    assert err.max() > err[first] + 0.01  # the arm yields once pressed
    lo, up, qdot = np.array(log.lower), np.array(log.upper), np.array(log.qdot)
    v = np.deg2rad(25.0)
    assert (up[touched] < v - 1e-6).any() or (lo[touched] > -v + 1e-6).any()  # bounds reshaped
    figures = summarise(scenario, log, np.full(7, -np.inf), np.full(7, np.inf), np.deg2rad(25.0))
    assert figures["commanded_bound_excess_rad_s"] <= 1e-9
    assert figures["safe_stop_steps"] == 0
    assert t[-1] == pytest.approx(3.48, abs=0.03)
    assert (np.abs(qdot) <= np.deg2rad(25.0) + 1e-9).all()


def test_experiment_names_and_cli():
    import argparse

    from pps_bt.control.cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["experiment", "modulated-target", "--out", "x", "--runs", "3"])
    assert args.runs == 3 and args.name == "modulated-target"
    assert set(SCENARIOS) == {"static-target", "modulated-target", "circle", "tactile-push"}
    assert SCENARIOS["modulated-target"].hand_valence == -0.5  # thesis §3.3.3
    assert SCENARIOS["modulated-target"].head_valence == 1.0
    with pytest.raises(ControllerConfigError, match="static-target"):
        run_experiment("nope", "/tmp")
