"""The replay's cheap paths give what the slow ones gave: the playback's kept index, the
arms' stimuli kept until the OPC's content changes, the closed-form rotation checks."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from pps_bt.bags.playback import _EPS, _Held
from pps_bt.control.targets import _is_rotation
from pps_bt.knowledge import OPC, Agent, Object
from pps_bt.skills.arm import rotation_angle, shared_stimuli


def test_the_kept_index_finds_what_a_search_finds() -> None:
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.choice([0.02, 0.02, 0.04, 0.1], size=200))
    held = _Held(times.tolist(), list(range(len(times))))
    # a clock stepping by periods (on and off the sample times), then jumps both ways
    queries = [times[0] - 0.5, *np.arange(times[0] - 0.1, times[-1] + 0.1, 0.02),
               *rng.uniform(times[0] - 1.0, times[-1] + 1.0, size=300),
               *(times[rng.integers(0, len(times), size=50)] - 0.5 * _EPS)]
    for t in queries:
        want = int(np.searchsorted(times, t + _EPS, side="right")) - 1
        assert held.index(float(t)) == want
        assert held.at(float(t)) == max(want, 0)
    assert _Held([], []).at(1.0) is None


def test_stimuli_are_built_again_only_when_the_opc_content_changes() -> None:
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    opc.add(Object(name="cup", position=(-0.3, 0.0, 0.0)), source="perception")
    built: list[int] = []

    def stimuli() -> list[str]:
        built.append(1)
        return sorted(e.name for e in (*opc.objects(), *opc.agents()))

    per_period = shared_stimuli(stimuli, opc)
    assert per_period() == ["cup"] and len(built) == 1
    for k in range(5):  # perception's "still seen": a stamp refresh, nothing new
        now[0] = 0.02 * (k + 1)
        opc.set("cup", source="perception")
        assert per_period() == ["cup"]
    assert len(built) == 1
    opc.set("cup", source="perception", position=(-0.31, 0.0, 0.0))  # a real change
    per_period()
    opc.add(Agent(name="partner"), source="perception")
    assert per_period() == ["cup", "partner"] and len(built) == 3
    opc.delete("cup", source="perception")
    assert per_period() == ["partner"] and len(built) == 4
    kept = per_period()
    kept.append("mine")  # each caller gets its own list
    assert per_period() == ["partner"]


def test_rotation_angle_is_the_rotation_vector_norm() -> None:
    rng = np.random.default_rng(5)
    for _ in range(500):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.choice([rng.uniform(0.0, np.pi), 10.0 ** rng.uniform(-9, -1),
                            np.pi - 10.0 ** rng.uniform(-9, -1)])
        R = Rotation.from_rotvec(angle * axis).as_matrix()
        assert abs(rotation_angle(R) - np.linalg.norm(
            Rotation.from_matrix(R).as_rotvec())) < 1e-12


def test_the_rotation_check_agrees_with_allclose_and_det() -> None:
    rng = np.random.default_rng(7)
    for k in range(1000):
        M = Rotation.random(random_state=k).as_matrix() + rng.normal(
            0.0, 10.0 ** rng.uniform(-8, -4), (3, 3))
        if rng.random() < 0.3:
            M = -M  # a reflection
        want = bool(np.allclose(M.T @ M, np.eye(3), atol=1e-6) and np.linalg.det(M) >= 0)
        assert _is_rotation(M.tolist()) == want


def test_arms_of_one_period_share_a_pps_evaluation_only_when_it_is_the_same() -> None:
    from pathlib import Path

    from pps_bt.bags.playback import BagPlayback
    from pps_bt.pps import PeripersonalSpace, Stimulus
    from pps_bt.skills import ArmConfig, ReactiveArm

    robot = BagPlayback(Path(__file__).parent / "bags" / "give_octopus", start_s=2.0)
    hand = robot.hand_pose("left")[:3, 3]
    stimuli = [Stimulus(name="partner/head", p_root=hand + [0.0, 0.0, 0.05], radius=0.1,
                        valence=1.0, contactable=False),
               Stimulus(name="cup", p_root=hand + [0.05, 0.0, 0.0], radius=0.04, valence=0.0,
                        contactable=False)]
    right = ReactiveArm(robot, ArmConfig(side="right"), stimuli=stimuli)
    left = ReactiveArm(robot, ArmConfig(side="left", with_torso=False), stimuli=stimuli)
    assert right.pps is left.pps  # the default space, shared
    calls: list[float] = []
    evaluate = PeripersonalSpace.evaluate

    def counted(self: PeripersonalSpace, *args: object) -> object:
        calls.append(robot.time)
        return evaluate(self, *args)  # type: ignore[arg-type]

    PeripersonalSpace.evaluate = counted  # type: ignore[assignment,method-assign]
    try:
        alone = ReactiveArm(robot, ArmConfig(side="left", with_torso=False), stimuli=stimuli,
                            pps=PeripersonalSpace(threshold=0.1))
        alone.step()
        left.step()
        right.step()  # the same space, backend, time and stimuli: left's evaluation
        assert len(calls) == 2
        assert _points(left) == _points(alone) and left.last_points
        left.step()  # stepped twice in one period: evaluated again
        assert len(calls) == 3
        for arm in (left, alone):
            arm.ignore_stimuli(("cup",))
        robot.step()
        left.step()
        right.step()  # left left the cup out: right evaluates its own
        alone.step()
        assert len(calls) == 6 and _points(left) == _points(alone)
    finally:
        PeripersonalSpace.evaluate = evaluate  # type: ignore[method-assign]


def _points(arm: object) -> list[tuple[str, float]]:
    return [(p.link, round(p.activation, 12)) for p in arm.last_points]  # type: ignore[attr-defined]
