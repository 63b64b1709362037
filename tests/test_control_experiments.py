"""The controller in the simulated world: a tactile push (Fig. 4.2) and the experiment CLI."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.control import ControllerConfigError
from pps_bt.experiments.control import (
    EXPERIMENTS,
    SCENARIOS,
    Scenario,
    run_episode,
    run_experiment,
    summarise,
)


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


def test_leaning_head_kept_15cm_away_by_the_default_and_not_by_the_published_rule(world):
    """§3.3.3 (head θ = +1 leaning in at 0.2 m/s to 14 cm from the hand point): the default
    controller (lever-normalised rule, fingertip fields) keeps every arm and torso geom
    15 cm from the head and returns to the task; the thesis' setting, same partner, not."""
    from pps_bt.control import ControllerConfig, ReactiveController

    scenario = SCENARIOS["modulated-target"]
    c = ReactiveController(ControllerConfig())
    limits = (np.asarray(c.q_lower), np.asarray(c.q_upper), float(c.config.max_joint_speed))
    safe = summarise(scenario, run_episode(scenario, 4, world), *limits)
    assert safe["head_clearance_min_m"] >= 0.15
    assert safe["hand_error_max_m"] > 0.05  # it did give way
    assert safe["hand_error_after_leave_m"] < 0.01  # and came back
    assert safe["commanded_bound_excess_rad_s"] <= 1e-9
    assert safe["position_limit_excess_rad"] < 1e-3  # measured: servo compliance at a limit
    assert safe["safe_stop_steps"] == 0  # a push into a joint limit stops that joint only
    thesis = summarise(scenario, run_episode(scenario, 4, world,
                                             controller={"avoidance_rule": "published"},
                                             fingertips=False, hand_back=False), *limits)
    assert thesis["head_clearance_min_m"] < 0.12


def test_experiment_names_and_cli():
    import argparse

    from pps_bt.experiments.experiment_cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["experiment", "modulated-target", "--out", "x", "--runs", "3"])
    assert args.runs == 3 and args.name == "modulated-target"
    assert set(SCENARIOS) == {"static-target", "modulated-target", "circle", "tactile-push"}
    assert set(EXPERIMENTS) == {*SCENARIOS, "head-speed-sweep", "rule-sweep",
                                "planner-tracking", "pursuit"}
    assert SCENARIOS["modulated-target"].hand_valence == -0.5  # thesis §3.3.3
    assert SCENARIOS["modulated-target"].head_valence == 1.0
    with pytest.raises(ControllerConfigError, match="static-target"):
        run_experiment("nope", "/tmp")


def test_experiment_cli_runs_the_published_rule_on_the_thesis_skin(tmp_path, capsys):
    import json

    from pps_bt.cli import main

    rc = main(["experiment", "tactile-push", "--out", str(tmp_path), "--rule", "published",
               "--no-fingertips"])
    assert rc == 0
    summary = json.loads((tmp_path / "tactile-push-published-58taxels.json").read_text())
    assert summary["controller"] == {"avoidance_rule": "published"}
    assert summary["fingertips"] is False
    assert summary["aggregate"]["tactile_steps_min"] > 0  # the probe was felt
    assert (tmp_path / "tactile-push-published-58taxels.png").exists()
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["experiment"] == "tactile-push"


def _two_geom_model(extra: str = ""):
    import mujoco

    xml = f"""<mujoco><worldbody>
      <geom name="head" type="sphere" size="0.1" pos="0.3 0 0.2"/>
      <geom name="cap" type="capsule" size="0.03" fromto="-0.1 0 0 0.1 0 0"/>
      {extra}
    </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    return m, d


def test_min_geom_distance_sphere_to_capsule_by_hand():
    from pps_bt.experiments.control import min_geom_distance

    m, d = _two_geom_model('<geom name="far" type="box" size="0.05 0.05 0.05" pos="0 0 -1"/>')
    head, cap, far = (m.geom(n).id for n in ("head", "cap", "far"))
    # closest capsule axis point (0.1, 0, 0); centre distance sqrt(0.2² + 0.2²); minus both radii
    expected = np.hypot(0.2, 0.2) - 0.1 - 0.03
    dist, g = min_geom_distance(m, d, head, (far, cap))
    assert dist == pytest.approx(expected, abs=1e-6)
    assert g == cap
    # the far box: nearest box point (0.05, 0, -0.95), minus the sphere radius
    dist_far, g_far = min_geom_distance(m, d, head, (far,))
    assert g_far == far
    assert dist_far == pytest.approx(np.linalg.norm([0.25, 0.0, 1.15]) - 0.1, abs=1e-6)
    assert dist_far > dist
    # nothing within distmax -> (distmax, -1)
    assert min_geom_distance(m, d, head, (far,), distmax_m=0.5) == (0.5, -1)


def test_robot_geoms_are_the_right_arm_and_torso(world):
    import mujoco

    from pps_bt.experiments.control import robot_geoms

    geoms = robot_geoms(world.model, "right")
    bodies = {world.model.body(int(world.model.geom_bodyid[g])).name for g in geoms}
    assert {"icub/r_forearm", "icub/r_hand_dh", "icub/r_index_2", "icub/chest"} <= bodies
    assert not any("l_" in b.split("/")[-1][:2] or "leg" in b for b in bodies)
    head = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, "human_head")
    assert head >= 0 and head not in geoms
    with pytest.raises(ControllerConfigError, match="shoulder_1"):
        robot_geoms(world.model, "right", prefix="nobody/")


def test_head_speed_changes_the_script_timing():
    base = SCENARIOS["modulated-target"]
    slow = base.with_head_speed(0.05, 0.6)
    assert slow.head_speed_m_s == 0.05
    # 0.6 m at 0.05 m/s + 2 s hold: the head leans back at 2 + 7 + 14 s, partner gone 3.5 s later
    assert slow.leave_s == pytest.approx(26.5)
    assert slow.duration_s == pytest.approx(31.5)
    fast = base.with_head_speed(0.2, 0.5)
    assert (fast.leave_s, fast.duration_s) == (base.leave_s, base.duration_s)
    with pytest.raises(ControllerConfigError, match="head_speed_m_s"):
        base.with_head_speed(0.0, 0.5)


def test_planner_tracking_follows_the_hand_path(tmp_path):
    from pps_bt.experiments.control import THESIS_TRACKING_M, run_planner_tracking

    summary = run_planner_tracking(tmp_path, seed=0, runs=1)
    run = summary["per_run"][0]
    assert run["planned"] and run["non_ok_steps"] == 0
    # the hand within the thesis' mean tracking error (§5.3.4: 0.0132 m), at rest at the goal
    assert run["hand_error_mean_m"] < THESIS_TRACKING_M["hand"]
    assert run["hand_error_max_m"] < 0.05
    assert run["hand_error_final_m"] < 0.01
    # the elbow tracked beside the hand (track_cost): within issue 12's 20 mm goal (the
    # thesis: 17.4 mm); the bands alone left it about 37 mm behind
    assert run["elbow_error_mean_m"] < 0.02 and run["hand_error_mean_m"] < 0.01
    assert summary["track_cost"] > 0
    assert (tmp_path / "planner-tracking.json").exists()
    assert (tmp_path / "planner-tracking.png").exists()
    with pytest.raises(ControllerConfigError, match="band_radius_m"):
        run_planner_tracking(tmp_path, band_radius_m=0.0)


def test_new_experiment_names_in_the_cli():
    import argparse

    from pps_bt.experiments.experiment_cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["experiment", "head-speed-sweep", "--out", "x", "--speeds",
                              "0.05,0.2", "--speed-runs", "50,20"])
    assert args.name == "head-speed-sweep" and args.speeds == "0.05,0.2"
    args = parser.parse_args(["experiment", "planner-tracking", "--out", "x", "--band", "0.03"])
    assert args.band == 0.03
