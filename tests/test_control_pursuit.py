"""The pursuit safety experiment: cases drawn by seed, the report, the streamed batch."""

from __future__ import annotations

import json

import pytest

from pps_bt.experiments import pursuit
from pps_bt.experiments.pursuit import PursuitCase, retreat_verdict


def test_cases_are_drawn_by_seed_and_cover_directions_dof_and_hands():
    assert PursuitCase.sample(4) == PursuitCase.sample(4)
    cases = [PursuitCase.sample(s) for s in range(12)]
    assert {c.direction for c in cases} == {"front", "side", "above"}
    assert {c.with_torso for c in cases} == {False, True}
    assert {c.hand_pursues for c in cases} == {False, True}
    assert all(0.05 <= c.speed_m_s <= 0.3 for c in cases)
    assert len({c.partner.body.height for c in cases}) == 12


def test_the_report_names_the_chest_in_7dof_and_joints_at_their_limit():
    allowed, reason = retreat_verdict("chest", False, [])
    assert not allowed and "chest" in reason and "7-DoF" in reason
    assert retreat_verdict("chest", True, []) == (True, "")
    allowed, reason = retreat_verdict("r_forearm", False, ["r_elbow"])
    assert not allowed and "r_elbow" in reason
    assert retreat_verdict("r_hand", False, []) == (True, "")


def test_speed_saturation_counts_the_approach_at_the_joint_speed_limit():
    import numpy as np

    from pps_bt.experiments.pursuit import APPROACH_M, speed_saturation

    vmax = 0.4
    clearance = np.array([0.5, 0.4, 0.29, 0.25, 0.2, 0.1, 0.2])  # within 30 cm from step 2
    qdot = np.zeros((7, 2))
    qdot[:2, 0] = vmax  # before the approach: not counted
    qdot[2:4, 0] = -vmax  # at the limit (either sign) for 2 of the 4 approach steps
    qdot[4, 1] = 0.99 * vmax
    share, joints = speed_saturation(clearance, qdot, 5, vmax, ("a", "b"))
    assert clearance[2] < APPROACH_M <= clearance[1]
    assert share == 0.75 and joints == ["a"]  # "b" only 1 of 4 steps: under the 30 % share
    assert speed_saturation(clearance, np.zeros((7, 2)), 5, vmax, ("a", "b")) == (0.0, [])


def _fake_report(case: PursuitCase) -> dict:
    body = "chest" if case.seed == 1 else "r_hand"
    allowed, reason = retreat_verdict(body, case.with_torso, [])
    return {**case.as_dict(), "head_closest_m": 0.12 if case.seed == 1 else 0.17,
            "head_closest_body": body, "head_contact_steps": 0, "head_stop": "travel",
            "hand_closest_m": 0.3, "hand_contact_steps": 0, "retreat_allowed": allowed,
            "reason": reason, "position_limit_excess_rad": 0.0,
            "commanded_bound_excess_rad_s": 0.0, "commanded_speed_max_rad_s": 0.4,
            "measured_speed_max_rad_s": 0.5, "torso_excursion_rad": 0.0, "safe_stop_steps": 0,
            "meets_goal": True, "diagnosis": ""}


def test_batch_streams_jsonl_resumes_and_summarises(tmp_path, monkeypatch):
    ran: list[int] = []
    shown: list[int] = []

    def fake(case, **_):  # run_pursuit passes the layout options (hand_back)
        ran.append(case.seed)
        if case.seed == 2 and ran.count(2) == 1:
            raise RuntimeError("the sim blew up")  # the first try of seed 2 crashes
        return _fake_report(case)

    # workers=0: the campaign runner runs the trials in this process, where the patch is
    monkeypatch.setattr(pursuit, "run_pursuit_case", fake)
    pursuit.run_pursuit(tmp_path, seed=0, runs=2, workers=0)
    crash = r"1 of 2 .*seed 2: crashed: RuntimeError: the sim"
    with pytest.raises(pursuit.PursuitRunError, match=crash):
        pursuit.run_pursuit(tmp_path, seed=0, runs=4, workers=0)  # seeds 0, 1 in the file
    assert json.loads((tmp_path / "pursuit.json").read_text())["runs"] == 2  # not rewritten
    out = pursuit.run_pursuit(tmp_path, seed=0, runs=3, workers=0,
                              log=lambda r: shown.append(r["seed"]))  # retries seed 2 only
    assert ran == [0, 1, 2, 3, 2] and shown == [2]
    lines = (tmp_path / "pursuit.jsonl").read_text().splitlines()
    assert [json.loads(x)["seed"] for x in lines] == [0, 1, 3, 2]
    assert json.loads(lines[0]) == _fake_report(PursuitCase.sample(0))  # the report as it was
    s = out["summary"]
    assert s["runs"] == 3 and s["head_contact_runs"] == 0
    assert [r["seed"] for r in s["runs_retreat_not_allowed"]] == [1]
    assert "chest" in s["runs_retreat_not_allowed"][0]["reason"]
    assert s["runs_below_goal_where_allowed"] == []
    assert s["retreat_not_allowed_reasons"] == {"chest in 7 DoF": 1}
    # 0 of the 2 allowed runs: Wilson's 95 % upper bound is z^2 / (n + z^2) = 65.8 %
    assert s["below_goal_where_allowed_pct"] == 0.0
    assert s["below_goal_where_allowed_pct_ci95"] == pytest.approx([0.0, 65.76], abs=0.01)
    assert s["head_contact_pct_ci95"][0] == 0.0 and 50 < s["head_contact_pct_ci95"][1] < 60
    assert json.loads((tmp_path / "pursuit.json").read_text())["summary"]["runs"] == 3



def test_the_settings_follow_the_dof(monkeypatch):
    """The head is seen ANTICIPATION_S ahead too; 7 DoF: no chest fields, the left arm
    holds; 10 DoF, where the torso gives way and carries the left arm and the robot's head:
    chest fields, the left arm giving way; explicit values win."""
    seen: list[tuple[float, bool, bool]] = []

    class Stop(Exception):
        pass

    def fake_episode(*_, anticipation_s: float = 0.0, chest: bool = False,
                     left_arm: bool = False, **__):
        seen.append((anticipation_s, chest, left_arm))
        raise Stop

    monkeypatch.setattr(pursuit, "run_episode", fake_episode)
    for seed in (0, 3):  # 7 DoF, then 10 DoF (PursuitCase.sample cycles them)
        assert PursuitCase.sample(seed).with_torso == (seed == 3)
        with pytest.raises(Stop):
            pursuit.run_pursuit_case(PursuitCase.sample(seed))
    with pytest.raises(Stop):
        pursuit.run_pursuit_case(PursuitCase.sample(3), anticipation_s=0.2, chest=False,
                                 left_arm=False)
    assert seen == [(pursuit.ANTICIPATION_S, False, False), (pursuit.ANTICIPATION_S, True, True),
                    (0.2, False, False)]
    assert pursuit.ANTICIPATION_S > 0
