"""Boxes, scenes and the tabletop generator of §5.2.5."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.planning import (
    GOAL_BOX_SIZE_M,
    Box,
    Scene,
    SceneError,
    scene_from_objects,
    tabletop_scene,
)


@pytest.mark.parametrize(
    ("centre", "size"),
    [
        ((0.0, 0.0, float("nan")), (0.1, 0.1, 0.1)),
        ((0.0, 0.0, 0.0), (0.1, 0.0, 0.1)),
        ((0.0, 0.0, 0.0), (0.1, -0.1, 0.1)),
        ((0.0, 0.0), (0.1, 0.1, 0.1)),
        ((0.0, 0.0, 0.0), (0.1, 0.1, float("inf"))),
    ],
)
def test_box_rejects_nan_degenerate_and_malformed(centre, size):
    with pytest.raises(SceneError) as info:
        Box(centre, size, name="bad")
    assert isinstance(info.value, ConfigurationError)
    assert "bad" in str(info.value)


def test_box_arrays_are_read_only_and_bounds_consistent():
    b = Box.from_bounds((0.0, 1.0, 2.0), (0.5, 1.2, 2.1), name="b")
    assert np.allclose(b.centre_m, (0.25, 1.1, 2.05))
    assert np.allclose(b.size_m, (0.5, 0.2, 0.1))
    with pytest.raises(ValueError):
        b.centre_m[0] = 3.0


def test_signed_distance_outside_inside_and_on_face():
    b = Box((0.0, 0.0, 0.0), (0.2, 0.2, 0.2))
    assert b.signed_distance((0.3, 0.0, 0.0)) == pytest.approx(0.2)
    assert b.signed_distance((0.2, 0.2, 0.0)) == pytest.approx(np.hypot(0.1, 0.1))
    assert b.signed_distance((0.0, 0.0, 0.0)) == pytest.approx(-0.1)
    assert b.signed_distance((0.1, 0.0, 0.0)) == pytest.approx(0.0)


def test_segment_test_agrees_with_dense_sampling():
    rng = np.random.default_rng(1)
    box = Box((0.0, 0.0, 0.0), (0.2, 0.3, 0.1))
    hits = 0
    for _ in range(400):
        a, b = rng.uniform(-0.4, 0.4, size=(2, 3))
        s = np.linspace(0.0, 1.0, 4001)[:, None]
        pts = a + s * (b - a)
        inside = np.all((pts >= box.lower_m) & (pts <= box.upper_m), axis=1)
        q = np.abs(pts - box.centre_m) - box.size_m / 2.0
        depth = float(
            np.min(np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(1), 0.0))
        )
        sampled = bool(inside.any())
        exact = box.segment_hits(a, b)
        if sampled:
            assert exact
        if exact and not sampled:
            # only a grazing contact can slip between the samples
            assert depth < 2e-3
        hits += exact
    assert 50 < hits < 350  # both outcomes were exercised


def test_tabletop_scene_follows_section_5_2_5():
    counts = []
    for seed in range(50):
        scene = tabletop_scene(seed)
        assert scene == tabletop_scene(seed)  # seeded
        table = scene.obstacles[0]
        assert table.name == "table"
        goal = scene.goal
        assert np.allclose(goal.size_m, GOAL_BOX_SIZE_M)
        assert goal.lower_m[2] == pytest.approx(table.upper_m[2])  # the target stands on the table
        obstacles = scene.obstacles[1:]
        counts.append(len(obstacles))
        for o in obstacles:
            assert not o.overlaps(goal, 0.0)
            assert o.size_m[2] > goal.size_m[2]  # slightly taller than the target
            assert o.size_m[2] < goal.size_m[2] + 0.05
            assert o.lower_m[2] == pytest.approx(table.upper_m[2])
        assert scene.overlapping_pair() is None
    assert max(counts) <= 10
    assert min(counts) < max(counts)  # obstacles on the target are omitted, so the count varies


def test_overlapping_pair_names_the_boxes_and_ignores_touching():
    goal = Box((0.0, 0.0, 0.0), (0.15, 0.15, 0.15), name="goal")
    a = Box((0.5, 0.0, 0.0), (0.1, 0.1, 0.1), name="a")
    touching = Box((0.6, 0.0, 0.0), (0.1, 0.1, 0.1), name="touching")
    assert Scene((a, touching), goal).overlapping_pair() is None
    b = Box((0.55, 0.0, 0.0), (0.1, 0.1, 0.1), name="b")
    assert Scene((a, b), goal).overlapping_pair() == ("a", "b")
    on_goal = Box((0.1, 0.0, 0.0), (0.1, 0.1, 0.1), name="on_goal")
    assert Scene((on_goal,), goal).overlapping_pair() == ("on_goal", "goal")


@dataclass
class _Obj:
    name: str
    position: tuple[float, float, float]
    dimensions: tuple[float, float, float]
    present: bool = True


def test_scene_from_duck_typed_objects():
    objects = [
        _Obj("mug", (-0.3, 0.1, 0.0), (0.08, 0.08, 0.1)),
        _Obj("ball", (-0.4, 0.0, 0.0), (0.06, 0.06, 0.06)),
        _Obj("gone", (-0.2, 0.0, 0.0), (0.06, 0.06, 0.06), present=False),
    ]
    table = Box((-0.4, 0.0, -0.1), (0.5, 1.0, 0.05), name="table")
    scene = scene_from_objects(objects, target="ball", table=table)
    assert [b.name for b in scene.obstacles] == ["table", "mug"]
    assert scene.goal.name == "ball"
    assert np.allclose(scene.goal.centre_m, (-0.4, 0.0, 0.0))
    # the mug reaches 1.5 cm into the 0.15 m cube: the goal is trimmed on one axis about
    # its centre, so the two no longer share volume
    assert np.allclose(scene.goal.size_m, (0.12, GOAL_BOX_SIZE_M, GOAL_BOX_SIZE_M))
    assert scene.overlapping_pair() is None
    with pytest.raises(SceneError, match="no present, localised object named 'gone'"):
        scene_from_objects(objects, target="gone")
    with pytest.raises(SceneError, match="size_m"):
        scene_from_objects([_Obj("flat", (0, 0, 0), (0.1, 0.1, 0.0)), objects[1]], target="ball")


@dataclass
class _OpcObj:
    name: str
    position: tuple[float, float, float] | None
    dimensions: tuple[float, float, float] | None
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    present: bool = True


def test_from_opc_bounds_rotated_objects_and_skips_unlocalised():
    c, s = np.cos(np.pi / 8), np.sin(np.pi / 8)  # 45 deg about z
    objects = [
        _OpcObj("target", (-0.4, 0.0, 0.0), (0.05, 0.05, 0.05)),
        _OpcObj("book", (-0.3, 0.2, 0.0), (0.2, 0.0 + 0.02, 0.1), orientation=(c, 0.0, 0.0, s)),
        _OpcObj("lost", None, (0.1, 0.1, 0.1)),
        _OpcObj("blob", (-0.2, 0.3, 0.0), None),
    ]
    scene = Scene.from_opc(objects, target="target", default_size_m=0.05)
    book = next(b for b in scene.obstacles if b.name == "book")
    expected = (0.2 + 0.02) / np.sqrt(2)
    assert np.allclose(book.size_m, (expected, expected, 0.1))
    assert [b.name for b in scene.obstacles] == ["book", "blob"]
    assert np.allclose(scene.obstacles[1].size_m, 0.05)
    with pytest.raises(SceneError, match="unknown dimensions"):
        Scene.from_opc(objects, target="target")


def test_from_opc_clips_the_default_goal_box_above_the_table():
    """A small object on the table: the default 0.15 m goal box would reach into the table."""

    @dataclass
    class Obj:
        name: str
        position: tuple[float, float, float]
        dimensions: tuple[float, float, float]

    table = Box(centre_m=(-0.40, 0.10, -0.125), size_m=(0.50, 0.80, 0.05), name="table")
    duck = Obj("duck", (-0.40, 0.05, -0.06), (0.10, 0.08, 0.08))
    scene = Scene.from_opc([duck], target="duck", table=table)
    assert scene.overlapping_pair() is None
    g = scene.goal
    assert np.allclose(g.centre_m, duck.position)           # the hand still plans to the duck
    assert g.lower_m[2] == pytest.approx(-0.10)             # down to the table top, not into it
    assert np.allclose(g.size_m[:2], GOAL_BOX_SIZE_M)       # x, y untouched
    # an obstacle beside the target trims the goal on the side it stands
    can = Obj("can", (-0.40, 0.13, -0.05), (0.06, 0.06, 0.10))
    scene = Scene.from_opc([duck, can], target="duck", table=table)
    assert scene.overlapping_pair() is None
    assert scene.goal.upper_m[1] == pytest.approx(0.10)
    assert np.allclose(scene.goal.centre_m, duck.position)
