"""The packed entries of the control step pinned to the plain ones they stand for.

* :meth:`PeripersonalSpace.evaluate_frames_points` vs :meth:`evaluate_frames` +
  :meth:`tactile_points_skin` + a side filter (58 and 68 taxels, both backends): the same
  skin, the same points (1e-12), the same errors.
* :class:`PPSPoints`: a read-only sequence of the same :class:`PPSPoint` values.
* The controller's step on packed points vs on the same points as a tuple (the limit's
  own packed-row checks are in test_control_oracles).

All on seeded random inputs.
"""

from __future__ import annotations

import numpy as np
import pytest
from control_cases import HOME, random_arm_state

from pps_bt.control import ControllerConfig, ReactiveController, StaticTarget
from pps_bt.kernels.point_rows import POINT_ROW
from pps_bt.pps import (
    LinkPoseError,
    PeripersonalSpace,
    PPSPoint,
    PPSValueError,
    SkinLayout,
    Stimulus,
    TaxelNameError,
)
from pps_bt.pps.pps_point import PPSPoints


@pytest.fixture(scope="module")
def ctrl() -> ReactiveController:
    c = ReactiveController(ControllerConfig(with_torso=True))
    c.reset(HOME)
    return c


@pytest.fixture(scope="module", params=[False, True], ids=["58taxels", "68taxels"])
def spaces(request) -> tuple[PeripersonalSpace, PeripersonalSpace]:
    layout = SkinLayout.default(fingertips=request.param)
    return (PeripersonalSpace(layout=layout),
            PeripersonalSpace(layout=layout, backend="numpy"))


def link_rows(c: ReactiveController, pps: PeripersonalSpace) -> np.ndarray:
    rows = np.array([c.model.body(n).id for n in pps.layout.links], dtype=np.int64)
    rows.setflags(write=False)
    return rows


def random_scene(c: ReactiveController, pps: PeripersonalSpace, rng: np.random.Generator
                 ) -> tuple[list[Stimulus], dict[str, float]]:
    """Stimuli near the right hand and forearm (one sometimes moving), pressures on a few
    taxels of both arms (some past full scale, some zero)."""
    hand, mp = c.hand_position(), c.point_position("mp")
    stimuli = [Stimulus("hand", hand + rng.normal(0, 0.05, 3), 0.035, 0.0, False),
               Stimulus("head", mp + rng.normal(0, 0.08, 3), 0.1, float(rng.uniform(-1, 1)),
                        False, v_root=rng.normal(0, 0.3, 3) if rng.random() < 0.3 else None)]
    names = pps.layout.names
    chosen = rng.choice(len(names), size=int(rng.integers(0, 12)), replace=False)
    pressures = {names[i]: float(rng.choice([0.0, rng.uniform(0, 1.5)])) for i in chosen}
    return stimuli, pressures


def assert_same_points(a, b, atol: float = 0.0) -> None:
    assert len(a) == len(b)
    for p, r in zip(a, b, strict=True):
        assert (p.side, p.part, p.link, p.tactile) == (r.side, r.part, r.link, r.tactile)
        np.testing.assert_allclose(p.p_root, r.p_root, rtol=0, atol=atol)
        np.testing.assert_allclose(p.n_root, r.n_root, rtol=0, atol=atol)
        assert abs(p.activation - r.activation) <= atol


def test_point_rows_are_the_one_layout():
    from pps_bt.kernels import pps as kernels

    assert kernels._POINT_WIDTH == POINT_ROW.width == 9
    assert (POINT_ROW.p, POINT_ROW.n, POINT_ROW.activation, POINT_ROW.tactile,
            POINT_ROW.link) == (0, 3, 6, 7, 8)


def test_evaluate_frames_points_equals_evaluate_frames_and_touch(ctrl, spaces):
    fast, numpy_pps = spaces
    rng = np.random.default_rng(51)
    rows = link_rows(ctrl, fast)
    seen = {"visual": 0, "tactile": 0, "left": 0}
    for trial in range(60):
        data = ctrl.kinematics(random_arm_state(ctrl, rng, 0.4))
        stimuli, pressures = random_scene(ctrl, fast, rng)
        side = (None, "right", "left")[trial % 3]
        skin, visual = fast.evaluate_frames(data.xpos, data.xmat, rows, stimuli)
        expected = list(visual) + list(fast.tactile_points_skin(skin, pressures))
        if side is not None:
            expected = [p for p in expected if p.side == side]
        got_skin, got = fast.evaluate_frames_points(data.xpos, data.xmat, rows, stimuli,
                                                    pressures, side)
        assert isinstance(got, PPSPoints)
        np.testing.assert_array_equal(got_skin.features, skin.features)
        assert_same_points(got, expected)  # the same kernels: bit for bit
        assert got == tuple(expected)
        ref_skin, ref = numpy_pps.evaluate_frames_points(data.xpos, data.xmat, rows, stimuli,
                                                         pressures, side)
        np.testing.assert_allclose(ref_skin.features, skin.features, rtol=0, atol=1e-12)
        assert_same_points(got, ref, atol=1e-12)
        for p in got:
            seen["tactile" if p.tactile else "visual"] += 1
            seen["left"] += p.side == "left"
    assert min(seen.values()) > 5


def test_evaluate_frames_points_raises_as_the_plain_entries(ctrl, spaces):
    for pps in spaces:
        rows = link_rows(ctrl, pps)
        data = ctrl.kinematics(HOME)
        stimuli = [Stimulus("hand", ctrl.hand_position() + [0, 0, 0.05], 0.03, 0.0, False)]
        skin, _ = pps.evaluate_frames(data.xpos, data.xmat, rows, stimuli)
        name = pps.layout.names[3]
        for bad in ({name: float("nan")}, {name: -0.1}, {name: float("inf")},
                    {name: None}, {name: "much"}, {"r_palm_99": 0.5},
                    {name: -1.0, "r_palm_99": 0.5}, {"r_palm_99": 0.5, name: -1.0}):
            with pytest.raises((PPSValueError, TaxelNameError)) as plain:
                pps.tactile_points_skin(skin, bad)
            with pytest.raises(type(plain.value)) as packed:
                pps.evaluate_frames_points(data.xpos, data.xmat, rows, stimuli, bad)
            assert str(packed.value) == str(plain.value)
        for odd in ({name: "0.5"}, {name: True}, {name: np.float32(0.25)}):  # float() reads them
            _, packed_points = pps.evaluate_frames_points(data.xpos, data.xmat, rows, stimuli, odd)
            assert_same_points([p for p in packed_points if p.tactile],
                               pps.tactile_points_skin(skin, odd), atol=1e-12)
        with pytest.raises(PPSValueError, match="side"):
            pps.evaluate_frames_points(data.xpos, data.xmat, rows, stimuli, None, "up")
        with pytest.raises(PPSValueError, match="one row per skin link"):
            pps.evaluate_frames_points(data.xpos, data.xmat, rows[:-1].copy(), stimuli)
        xmat = data.xmat.copy()
        xmat[rows[1], 0] = 2.0  # not a rotation
        with pytest.raises(LinkPoseError, match=pps.layout.links[1]):
            pps.evaluate_frames_points(data.xpos, xmat, rows, stimuli, {name: 0.5})
        xpos = data.xpos.copy()
        xpos[rows[0], 2] = np.nan
        with pytest.raises(LinkPoseError, match=pps.layout.links[0]):
            pps.evaluate_frames_points(xpos, data.xmat, rows, stimuli)


def test_pps_points_is_a_read_only_sequence_of_points(ctrl, spaces):
    pps = spaces[0]
    data = ctrl.kinematics(HOME)
    rows = link_rows(ctrl, pps)
    R = ctrl.hand_pose()[:3, :3]
    stimuli = [Stimulus("hand", ctrl.hand_position() + 0.12 * R[:, 2], 0.035, 0.0, False)]
    pressures = {pps.layout.names[0]: 0.4, pps.layout.names[-1]: 0.7}
    _, points = pps.evaluate_frames_points(data.xpos, data.xmat, rows, stimuli, pressures)
    assert len(points) >= 3 and bool(points)
    assert {p.tactile for p in points} == {False, True}
    as_tuple = tuple(points)
    assert all(isinstance(p, PPSPoint) for p in as_tuple)
    assert points[0] is as_tuple[0] and points[-1] is as_tuple[-1]  # built once
    assert points[1:] == as_tuple[1:] and list(points) == list(as_tuple)
    assert points == as_tuple and points == list(as_tuple) and as_tuple == points
    assert hash(points) == hash(as_tuple) and "PPSPoints" in repr(points)
    packed = points.point_rows
    assert packed.rows.shape == (len(points), POINT_ROW.width)
    assert not packed.rows.flags.writeable
    assert not points[0].p_root.flags.writeable
    for p, row in zip(points, packed.rows, strict=True):
        np.testing.assert_array_equal(row[:6], np.concatenate([p.p_root, p.n_root]))
        assert (row[6], bool(row[7])) == (p.activation, p.tactile)
        assert packed.links[int(row[8])] == p.link
        assert pps.layout.parts[int(row[8])] == (p.side, p.part)
    _, none = pps.evaluate_frames_points(data.xpos, data.xmat, rows, [])
    assert len(none) == 0 and not none and none == ()


def test_the_controller_steps_the_same_on_packed_points(ctrl):
    pps = PeripersonalSpace(layout=SkinLayout.default(fingertips=True))
    other = ReactiveController(ControllerConfig(with_torso=True))
    rng = np.random.default_rng(54)
    rows = link_rows(ctrl, pps)
    for c in (ctrl, other):
        c.reset(HOME)
    q = dict(HOME)
    goal = ctrl.hand_position() + np.array([0.02, -0.03, 0.03])
    active = 0
    try:
        for _ in range(40):
            data = ctrl.kinematics(q)
            stimuli, pressures = random_scene(ctrl, pps, rng)
            _, packed = pps.evaluate_frames_points(data.xpos, data.xmat, rows, stimuli,
                                                   pressures, "right")
            sample = StaticTarget(goal).sample(0.0)
            a = ctrl.step(q, sample, packed)
            b = other.step(q, sample, tuple(packed))
            for name in ("q_ref", "qdot", "qdot_solution", "lower", "upper"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
            assert (a.status, a.active_points) == (b.status, b.active_points)
            assert ctrl.pps_limit.points == other.pps_limit.points
            q.update(a.joint_references())
            active += a.active_points
    finally:
        for c in (ctrl, other):
            c.reset(HOME)
    assert active > 20
