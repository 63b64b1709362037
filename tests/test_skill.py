"""The skill contract: results that cannot lie about how a skill ended."""

import pytest

from pps_bt.skills import (
    FailureReason,
    Observation,
    Skill,
    SkillBase,
    SkillError,
    SkillResult,
    SkillStatus,
)


def test_done_statuses():
    assert [s for s in SkillStatus if s.done] == [
        SkillStatus.SUCCEEDED, SkillStatus.FAILED, SkillStatus.CANCELLED]


def test_failed_result_needs_a_reason_and_only_it_has_one():
    r = SkillResult(SkillStatus.FAILED, FailureReason.MISSED, "closed on nothing", 1.0, 3.5)
    assert r.duration_s == pytest.approx(2.5) and not r.ok
    with pytest.raises(SkillError, match="needs a reason"):
        SkillResult(SkillStatus.FAILED)
    with pytest.raises(SkillError, match="only a FAILED one"):
        SkillResult(SkillStatus.SUCCEEDED, FailureReason.MISSED)
    with pytest.raises(SkillError, match="final status"):
        SkillResult(SkillStatus.RUNNING)
    assert SkillResult(SkillStatus.SUCCEEDED, value=(1, 2)).ok


def test_observation_reads_a_backend():
    class Backend:
        time = 1.25

        def joint_positions(self):
            return {"r_elbow": 0.5}

        def joint_velocities(self):
            return {"r_elbow": -0.1}

        def skin_pressures(self):
            return {"r_palm_0": 0.3}

    obs = Observation.from_backend(Backend())
    assert obs.time == 1.25 and obs.q == {"r_elbow": 0.5}
    assert obs.dq["r_elbow"] == -0.1 and obs.skin["r_palm_0"] == 0.3


def test_a_skill_on_the_base_shows_its_status_and_result_and_meets_the_protocol():
    class Wave(SkillBase[int]):
        name = "wave"

        def start(self, goal):
            self._status = SkillStatus.RUNNING

        def step(self, obs):
            self._status = SkillStatus.SUCCEEDED
            self._result = SkillResult(SkillStatus.SUCCEEDED, value=3)
            return self._status

        def cancel(self):
            pass

    wave = Wave()
    assert wave.status is SkillStatus.IDLE and wave.result is None
    wave.start(None)
    assert wave.status is SkillStatus.RUNNING and wave.result is None
    assert wave.step(Observation(0.0, {})) is SkillStatus.SUCCEEDED and wave.result.value == 3
    assert isinstance(wave, Skill)


def test_the_goal_check_names_the_skill_the_goal_and_the_arms():
    from dataclasses import dataclass

    from pps_bt.skills import SkillGoalError

    @dataclass
    class PointGoal:
        side: str | None

    class Point(SkillBase[None]):
        pass

    skill = Point()
    with pytest.raises(SkillGoalError, match="Point needs a PointGoal, got str"):
        skill._check_goal("left", PointGoal, {"right": object()})
    with pytest.raises(SkillGoalError, match=r"no left arm given; arms: \['right'\]"):
        skill._check_goal(PointGoal("left"), PointGoal, {"right": object()})
    skill._check_goal(PointGoal(None), PointGoal, {"right": object()})  # any arm will do
    skill._check_goal(PointGoal("left"), PointGoal)  # no arms to check against
