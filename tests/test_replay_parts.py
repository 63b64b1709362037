"""The replay's cheap paths give what the slow ones gave: the playback's kept index, the
arms' stimuli kept until the OPC's content changes, the closed-form rotation checks."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from pps_bt.bags.playback import _EPS, _Held
from pps_bt.control.targets import _is_rotation
from pps_bt.experiments.replay_tree import _per_period
from pps_bt.knowledge import OPC, Agent, Object
from pps_bt.skills.arm import rotation_angle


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

    per_period = _per_period(stimuli, opc)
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
