"""Objects: plane fit, surfaces, table and in-hand extraction, recognition, tracking."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import OPC, Agent
from pps_bt.perception import (
    UNKNOWN,
    AreaMap,
    AreaRegion,
    CatalogueRecogniser,
    HandKeypoint,
    InHandExtractor,
    KnownObject,
    ObjectObservation,
    ObjectTracker,
    TableObjectExtractor,
    TableRegion,
    fit_plane_ransac,
)
from pps_bt.perception.depth_map import DepthMap
from pps_bt.perception.objects import HUE_BINS
from pps_bt.robot.backend import CameraFrame

H, W, F = 240, 320, 257.3
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])
# a camera 1 m above the table, looking straight down (OpenCV: x right, y down, z out)
T_DOWN = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]])
RED, BLUE, GREY = (220, 30, 30), (40, 80, 220), (128, 128, 128)


def _scene(boxes: list[tuple[tuple[float, float], float, float, tuple[int, int, int]]],
           time: float = 0.0) -> tuple[DepthMap, np.ndarray]:
    """A grey table at z = 0 seen from above with flat boxes ((x, y), half size, height,
    colour) on it: their top faces."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    x, y = (u - W / 2) / F, -(v - H / 2) / F  # at depth 1 m, root frame
    depth = np.ones((H, W), np.float32)
    image = np.empty((H, W, 3), np.uint8)
    image[:] = GREY
    for (cx, cy), half, height, colour in boxes:
        z = 1.0 - height
        inside = (np.abs(x * z - cx) <= half) & (np.abs(y * z - cy) <= half)
        depth[inside] = z
        image[inside] = colour
    frame = CameraFrame("left_eye", image, K, T_DOWN, time)
    return DepthMap.from_depth(frame, depth, np.ones((H, W), bool), "synthetic"), image


TABLE = TableRegion("table", (0.0, 0.0), (0.4, 0.3), 0.0)


def test_plane_fit_recovers_a_tilted_plane_among_outliers() -> None:
    rng = np.random.default_rng(1)
    n = np.array([0.05, -0.03, 1.0])
    n /= np.linalg.norm(n)
    xy = rng.uniform(-0.5, 0.5, (3000, 2))
    z = (0.2 - n[0] * xy[:, 0] - n[1] * xy[:, 1]) / n[2] + rng.normal(0, 0.001, 3000)
    pts = np.column_stack([xy, z])
    pts[:600] += rng.uniform(0.02, 0.3, (600, 3)) * [0, 0, 1]  # clutter above it
    plane = fit_plane_ransac(pts, rng=np.random.default_rng(0))
    assert plane is not None
    assert np.degrees(np.arccos(plane.normal @ n)) < 0.3
    assert plane.offset == pytest.approx(0.2, abs=0.002)
    assert plane.inliers >= 2300
    assert fit_plane_ransac(np.zeros((2, 3))) is None
    # a wall is no table
    wall = np.column_stack([xy[:, 0], np.zeros(3000), xy[:, 1]])
    assert fit_plane_ransac(wall) is None
    with pytest.raises(ConfigurationError, match="N, 3"):
        fit_plane_ransac(np.zeros((5, 2)))


def test_table_objects_from_a_synthetic_view() -> None:
    depth, image = _scene([((0.10, 0.05), 0.03, 0.02, RED), ((-0.12, -0.06), 0.025, 0.02, BLUE)])
    scene = TableObjectExtractor([TABLE]).process(depth, image)
    plane = scene.planes["table"]
    assert plane.offset == pytest.approx(0.0, abs=1e-3) and plane.tilt_rad < 1e-3
    found = sorted(scene.objects, key=lambda o: -o.position[0])
    assert len(found) == 2
    for o, (x, y), half, rgb in zip(found, [(0.10, 0.05), (-0.12, -0.06)], [0.03, 0.025],
                                    [RED, BLUE], strict=True):
        assert np.linalg.norm(o.position - [x, y, 0.01]) < 0.006
        assert np.allclose(sorted(o.dimensions[:2]), 2 * half, atol=0.008)
        assert np.allclose(o.colour, np.asarray(rgb) / 255, atol=0.02)
        assert o.table == "table" and o.in_hand_of is None and len(o.points) > 20
        assert not o.points.flags.writeable


def test_touching_objects_of_two_colours_are_two_objects() -> None:
    depth, image = _scene([((0.0, 0.0), 0.03, 0.02, RED), ((0.06, 0.0), 0.03, 0.02, BLUE)])
    objects = TableObjectExtractor([TABLE]).process(depth, image).objects
    assert len(objects) == 2
    xs = sorted(o.position[0] for o in objects)
    assert xs == pytest.approx([0.0, 0.06], abs=0.01)


def test_no_valid_depth_and_bad_arguments() -> None:
    depth, image = _scene([])
    empty = DepthMap(depth.camera, np.full((H, W), np.nan), np.zeros((H, W), bool),
                     np.full((H, W, 3), np.nan), K, T_DOWN, 0.0, "synthetic")
    table = TableObjectExtractor([TABLE])
    assert table.process(empty, image).objects == ()
    assert table.process(depth, image).objects == ()  # a bare table: nothing invented
    hand = HandKeypoint("partner", "right_hand", (0.0, 0.0, 0.3))
    assert InHandExtractor().process(empty, image, [hand]) == ()
    with pytest.raises(ConfigurationError, match="uint8"):
        table.process(depth, image.astype(float))
    with pytest.raises(ConfigurationError, match="uint8"):
        table.process(depth, image[:100])
    with pytest.raises(ConfigurationError, match="DepthMap"):
        table.process(image, image)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="TableRegion"):
        TableObjectExtractor([])
    with pytest.raises(ConfigurationError, match="finite"):
        HandKeypoint("partner", "right_hand", (np.nan, 0, 0))


def test_an_object_in_a_hand_seen_from_above() -> None:
    # a skin-coloured hand disc at 0.3 m with a red block on it; the table further away
    depth, image = _scene([((0.0, 0.0), 0.035, 0.30, (225, 180, 160)),
                           ((0.0, 0.0), 0.02, 0.36, RED)])
    hand = HandKeypoint("partner", "right_hand", (0.0, 0.0, 0.30), radius=0.035)
    held = InHandExtractor().process(depth, image, [hand])
    assert len(held) == 1
    assert held[0].in_hand_of == "partner/right_hand"
    assert np.linalg.norm(held[0].position[:2]) < 0.005
    empty = HandKeypoint("partner", "left_hand", (0.25, 0.2, 0.30))
    assert InHandExtractor().process(depth, image, [empty]) == ()


def _observation(position: tuple[float, float, float], rgb: tuple[float, float, float],
                 dims: tuple[float, float, float], time: float = 0.0,
                 label: str | None = None, holder: str | None = None) -> ObjectObservation:
    from pps_bt.perception.recognition import lab_hue

    hist = np.zeros(HUE_BINS)
    hue, _ = lab_hue(rgb)
    hist[int(hue // 10) % HUE_BINS] = 1.0
    return ObjectObservation(position, dims, rgb, hist, 0.0, np.zeros((5, 3)), (0, 0, 1, 1),
                             "left_eye", time, label=label, label_confidence=0.8 if label else 0,
                             in_hand_of=holder)


CATALOGUE = (KnownObject("duck", (0.95, 0.85, 0.1), (0.08, 0.06, 0.07)),
             KnownObject("bottle", (0.15, 0.35, 0.85), (0.056, 0.056, 0.18)),
             KnownObject("ladybug", (0.85, 0.1, 0.1), (0.07, 0.055, 0.04)))


def test_recogniser_labels_by_colour_and_size_and_says_unknown() -> None:
    rec = CatalogueRecogniser(CATALOGUE)
    duck = rec.recognise(_observation((0, 0, 0), (0.7, 0.62, 0.05), (0.06, 0.075, 0.068)))
    assert duck.label == "duck" and duck.confidence > 0.5  # darker yellow, turned
    assert rec.recognise(_observation((0, 0, 0), (0.1, 0.3, 0.9), (0.05, 0.05, 0.17))
                         ).label == "bottle"
    # yellow but far too big; green, a colour nothing known has
    assert rec.recognise(_observation((0, 0, 0), (0.95, 0.85, 0.1), (0.3, 0.3, 0.3))
                         ).label == UNKNOWN
    assert rec.recognise(_observation((0, 0, 0), (0.2, 0.7, 0.25), (0.055, 0.055, 0.08))
                         ).label == UNKNOWN
    with pytest.raises(ConfigurationError, match="unique"):
        CatalogueRecogniser(CATALOGUE + CATALOGUE[:1])
    with pytest.raises(ConfigurationError, match="rgb"):
        KnownObject("x", (2.0, 0, 0), (0.1, 0.1, 0.1))


def test_tracker_keeps_identity_expires_and_writes_the_opc() -> None:
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    opc.add(Agent(name="partner"), source="test")
    areas = AreaMap((AreaRegion("robot", (-1, -1, -1), (0, 1, 1)),), default="shared")
    tracker = ObjectTracker(areas)
    duck = (0.95, 0.85, 0.1)
    for k in range(5):  # the duck drifts 1 cm a frame; a bottle stands still
        now[0] = 0.1 * k
        tracker.update([_observation((-0.3 + 0.01 * k, 0.1, 0.0), duck, (0.08, 0.06, 0.07),
                                     now[0], "duck", "partner/right_hand"),
                        _observation((-0.4, -0.1, 0.0), (0.1, 0.3, 0.9), (0.05, 0.05, 0.18),
                                     now[0], "bottle")], now[0])
        tracker.write(opc)
    names = [t.name for t in tracker.tracks]
    assert names == ["duck", "bottle"]
    assert opc.get("duck").area == "robot" and opc.get("duck").present
    assert [e.name for e in opc.ask("kind == object and relation(partner, holds, self)")] == [
        "duck"]
    assert opc.get("duck").properties["holder"] == "partner/right_hand"
    assert len(tracker.point_cloud("duck")) == 5
    # the duck is put on the table: no holder; then it is gone for longer than the lifetime
    now[0] = 0.5
    tracker.update([_observation((-0.26, 0.1, 0.0), duck, (0.08, 0.06, 0.07), 0.5, "duck")], 0.5)
    tracker.write(opc)
    assert opc.relations(verb="holds") == [] and "holder" not in opc.get("duck").properties
    now[0] = 2.0
    tracker.update([], 2.0)
    tracker.write(opc)
    assert not opc.get("duck").present and not opc.get("bottle").present
    # seen again elsewhere, the same duck (not a second one)
    tracker.update([_observation((0.2, 0.3, 0.0), duck, (0.08, 0.06, 0.07), 2.0, "duck")], 2.0)
    tracker.write(opc)
    assert [t.name for t in tracker.tracks if t.present] == ["duck"]
    assert opc.get("duck").present and opc.get("duck").area == "shared"
    now[0] = 40.0
    tracker.update([], 40.0)
    tracker.write(opc)
    assert "duck" not in opc and tracker.tracks == ()
    with pytest.raises(ConfigurationError, match="before"):
        tracker.update([], 1.0)
    with pytest.raises(ConfigurationError, match="no tracked object"):
        tracker.point_cloud("duck")


def test_a_single_sighting_is_not_an_object() -> None:
    tracker = ObjectTracker()
    tracker.update([_observation((0, 0, 0), (0.9, 0.1, 0.1), (0.07, 0.05, 0.04), 0.0,
                                 "ladybug")], 0.0)
    assert tracker.tracks == ()
