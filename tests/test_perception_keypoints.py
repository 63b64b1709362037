"""Keypoints 2D -> 3D: the stand-in detector, the lifting, bone clamping, the median
filter and the oracle, on synthetic cameras and depth with known answers (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.perception import (
    DepthMap,
    Keypoints2D,
    OracleConfig,
    OracleSkeletons,
    ProjectedKeypoints,
    ProjectionNoise,
    RendererDepth,
    SkeletonConfig,
    SkeletonLifter,
    image_fault,
    lift,
)
from pps_bt.robot import CameraFrame

W, H = 320, 240
K = np.array([[257.3, 0.0, 160.0], [0.0, 257.3, 120.0], [0.0, 0.0, 1.0]])
EXACT = SkeletonConfig(surface_offset_m={}, median_window=1)


def frame(depth: np.ndarray | None = None, t: float = 0.0, name: str = "left_eye",
          image: np.ndarray | None = None) -> CameraFrame:
    """A camera at the root origin looking along +z (T_root_camera = identity)."""
    if image is None:
        image = np.random.default_rng(0).integers(30, 220, (H, W, 3), dtype=np.uint8)
    return CameraFrame(name, image, K, np.eye(4), t, depth)


def plane(z: float = 1.0) -> np.ndarray:
    return np.full((H, W), z, dtype=np.float32)


def depth_map(depth: np.ndarray, t: float = 0.0) -> DepthMap:
    return RendererDepth().process(frame(depth, t))


def back_project(u: float, v: float, z: float) -> np.ndarray:
    return np.array([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z])


def kp(names: dict[str, tuple[float, float]], conf: float = 0.9, t: float = 0.0,
       person: str = "p") -> Keypoints2D:
    return Keypoints2D(person, tuple(names), np.array(list(names.values()), dtype=float),
                       np.full(len(names), conf), "left_eye", t)


def test_lifting_is_the_window_mean_of_the_depth_points() -> None:
    out = lift(kp({"head": (100.0, 60.0)}), depth_map(plane(1.2)), EXACT)
    np.testing.assert_allclose(out.parts["head"][0], back_project(100, 60, 1.2), atol=1e-5)
    assert out.parts["head"][1] == pytest.approx(0.9)
    # The default config pushes the point back along the ray by the part's radius.
    out = lift(kp({"head": (100.0, 60.0)}), depth_map(plane(1.2)))
    p, q = out.parts["head"][0], back_project(100, 60, 1.2)
    assert np.linalg.norm(p - q) == pytest.approx(0.10, abs=1e-4)
    np.testing.assert_allclose(np.cross(p, q), 0.0, atol=1e-5)  # on the same ray


def test_window_gates_out_the_background_and_needs_valid_depth() -> None:
    d = plane(3.0)
    d[:, :100] = 1.0  # the person's edge runs at u = 99.5; the wall is 2 m behind
    out = lift(kp({"left_shoulder": (98.0, 100.0)}), depth_map(d), EXACT)
    assert out.parts["left_shoulder"][0][2] == pytest.approx(1.0, abs=1e-6)
    d[90:110, 80:120] = np.nan  # no depth near the keypoint
    out = lift(kp({"left_shoulder": (98.0, 100.0)}), depth_map(d), EXACT)
    assert out.parts == {} and out.rejected == {"left_shoulder": "no_depth"}


def test_a_keypoint_in_stereos_shadow_below_a_nearer_forearm_is_not_lifted_onto_it() -> None:
    # a forearm 0.4 m away across rows < 120; the hip behind it at 0.8 m, without depth in
    # the band stereo leaves beside a nearer edge (rows 120-123)
    d = plane(0.8)
    d[:120] = 0.4
    d[120:124] = np.nan
    out = lift(kp({"left_hip": (160.0, 120.0)}), depth_map(d), EXACT)
    assert out.parts == {} and out.rejected == {"left_hip": "no_depth"}
    # on the forearm itself, or below the band, a keypoint is lifted as before
    out = lift(kp({"left_hip": (160.0, 116.0), "right_hip": (160.0, 128.0)}), depth_map(d),
               EXACT)
    assert out.parts["left_hip"][0][2] == pytest.approx(0.4, abs=1e-6)
    assert out.parts["right_hip"][0][2] == pytest.approx(0.8, abs=1e-6)
    with pytest.raises(ConfigurationError, match="centre_valid_share"):
        SkeletonConfig(centre_valid_share=1.5)


def test_low_confidence_keypoints_are_not_lifted() -> None:
    out = lift(kp({"head": (100.0, 60.0)}, conf=0.69), depth_map(plane()), EXACT)
    assert out.parts == {} and out.rejected["head"] == "low_confidence"


def test_hand_extrapolated_from_the_wrist_along_the_forearm() -> None:
    d = depth_map(plane(1.0))
    out = lift(kp({"right_elbow": (100.0, 100.0), "right_wrist": (140.0, 100.0)}), d, EXACT)
    elbow, wrist = back_project(100, 100, 1.0), back_project(140, 100, 1.0)
    np.testing.assert_allclose(out.parts["right_hand"][0], wrist + 0.25 * (wrist - elbow),
                               atol=1e-5)
    assert "right_wrist" not in out.parts
    out = lift(kp({"right_wrist": (140.0, 100.0)}), d, EXACT)
    assert out.rejected["right_hand"] == "hand_at_wrist"


def test_bone_lengths_clamped_and_implausible_bones_dropped() -> None:
    s = (30.0, 120.0)
    px_per_m = K[0, 0]  # at 1 m
    d = depth_map(plane(1.0))
    for length, expect in ((0.5, 0.30), (0.27, 0.27), (0.1, 0.30), (1.0, None)):
        e = (s[0] + length * px_per_m, s[1])
        out = lift(kp({"left_shoulder": s, "left_elbow": e}), d, EXACT)
        if expect is None:  # beyond twice the 0.35 m maximum: not a bone, not invented
            assert "left_elbow" not in out.parts
            assert out.rejected["left_elbow"] == "bone_implausible"
            continue
        got = np.linalg.norm(out.parts["left_elbow"][0] - out.parts["left_shoulder"][0])
        assert got == pytest.approx(expect, abs=2e-3)
        assert (out.rejected.get("left_elbow") == "bone_clamped") == (expect != 0.27)
    # shoulder centre - shoulder: 0.40 m is clamped to the nominal 0.25 m
    out = lift(kp({"shoulder_center": s, "left_shoulder": (s[0] + 0.4 * px_per_m, s[1])}), d,
               EXACT)
    bone = out.parts["left_shoulder"][0] - out.parts["shoulder_center"][0]
    assert np.linalg.norm(bone) == pytest.approx(0.25, abs=1e-4)


def test_median_filter_removes_a_one_frame_spike() -> None:
    lifter = SkeletonLifter(SkeletonConfig(surface_offset_m={}, median_window=3))
    names = {"head": (160.0, 60.0), "left_shoulder": (100.0, 120.0),
             "right_shoulder": (220.0, 120.0)}
    got = []
    for i, z in enumerate([1.0, 1.0, 1.6, 1.0, 1.0]):
        t = i / 30
        d = plane(1.0)
        d[40:80, 140:180] = z  # a depth outlier on the head only, in frame 2
        sk = lifter.process([kp(names, t=t)], depth_map(d, t))
        got.append(sk[0].parts["head"][0][2])
        assert [s.person for s in sk] == ["person_1"]
    assert max(got) == pytest.approx(1.0)
    raw = SkeletonLifter(EXACT)  # without the filter the spike shows
    d = plane(1.0)
    d[40:80, 140:180] = 1.6
    assert raw.process([kp(names)], depth_map(d))[0].parts["head"][0][2] == pytest.approx(1.6)


def test_two_people_keep_their_tracks_whatever_the_detector_order() -> None:
    lifter = SkeletonLifter(EXACT)
    left = {"head": (60.0, 60.0), "left_shoulder": (60.0, 100.0)}
    right = {"head": (260.0, 60.0), "left_shoulder": (260.0, 100.0)}
    d = depth_map(plane(1.0))
    first = lifter.process([kp(left, person="a"), kp(right, person="b")], d)
    ids = {round(float(sk.parts["head"][0][0]), 2): sk.person for sk in first}
    for i in range(1, 4):  # the detector's ids and order swap every frame
        pair = [kp(right, person="x", t=i), kp(left, person="y", t=i)]
        sks = lifter.process(pair[:: (-1) ** i], depth_map(plane(1.0), t=i / 30))
        assert {round(float(sk.parts["head"][0][0]), 2): sk.person for sk in sks} == ids
    assert len(set(ids.values())) == 2


def test_projected_keypoints_noise_misses_view_and_occlusion() -> None:
    truth = {"partner": {"head": back_project(160, 60, 1.0),
                         "left_shoulder": back_project(100, 120, 1.0),
                         "left_knee": back_project(160, 300, 1.0)}}  # below the image
    noise = ProjectionNoise(pixel_sigma_px=1.0, miss_rate=0.0)
    a = ProjectedKeypoints(noise=noise, seed=3)
    b = ProjectedKeypoints(noise=noise, seed=3)
    for det in (a, b):
        det.set_truth(truth)
    ka, kb = a.detect(frame(plane(1.0))), b.detect(frame(plane(1.0)))
    np.testing.assert_array_equal(ka[0].uv, kb[0].uv)  # seeded
    assert ka[0].names == ("head", "left_shoulder")    # out of view dropped
    assert np.abs(ka[0].uv - [[160, 60], [100, 120]]).max() < 5
    assert (ka[0].confidence >= 0.8).all()
    # the robot's arm 0.4 m from the eye in front of the shoulder: reported, low confidence
    d = plane(1.0)
    d[100:140, 80:120] = 0.4
    hidden = a.detect(frame(d))[0]
    shoulder = hidden.get("left_shoulder")
    head = hidden.get("head")
    assert shoulder is not None and head is not None
    assert shoulder[1] < 0.7 <= head[1]
    assert lift(hidden, depth_map(d)).rejected["left_shoulder"] == "low_confidence"
    # misses: with miss_rate 1 nothing is reported
    never = ProjectedKeypoints(noise=ProjectionNoise(miss_rate=1.0))
    never.set_truth(truth)
    assert never.detect(frame(plane())) == []


@pytest.mark.parametrize("value, fault", [(0, "black_frame"), (255, "saturated_frame"),
                                          (120, "flat_frame")])
def test_unusable_images_give_no_detections(value: int, fault: str) -> None:
    image = np.full((H, W, 3), value, dtype=np.uint8)
    assert image_fault(image) == fault
    det = ProjectedKeypoints(truth=lambda t: {"p": {"head": back_project(160, 60, 1.0)}})
    assert det.detect(frame(plane(), image=image)) == []
    assert image_fault(frame(plane()).image) is None


def test_bad_arguments_raise_clear_errors() -> None:
    with pytest.raises(ConfigurationError, match="unknown keypoints"):
        ProjectedKeypoints(names=("nose",))
    with pytest.raises(ConfigurationError, match="uv"):
        Keypoints2D("p", ("head",), np.zeros((2, 2)), np.ones(2), "left_eye", 0.0)
    with pytest.raises(ConfigurationError, match=r"\[0, 1\]"):
        Keypoints2D("p", ("head",), np.zeros((1, 2)), np.array([1.5]), "left_eye", 0.0)
    with pytest.raises(ConfigurationError, match="uint8"):
        image_fault(np.zeros((H, W), dtype=np.float32))
    with pytest.raises(ConfigurationError, match="depth map of"):
        lift(Keypoints2D("p", ("head",), np.ones((1, 2)), np.array([0.9]), "right_eye", 0.0),
             depth_map(plane()))
    with pytest.raises(ConfigurationError, match="carries no depth"):
        RendererDepth().process(frame(None))
    with pytest.raises(ConfigurationError, match="odd"):
        SkeletonConfig(window_px=6)
    with pytest.raises(ConfigurationError, match="finite"):
        ProjectedKeypoints(truth=lambda t: {"p": {"head": [np.nan, 0, 1]}}).detect(
            frame(plane()))
    with pytest.raises(ConfigurationError):
        CameraFrame("left_eye", np.zeros((H, W, 3), dtype=np.float32), K, np.eye(4), 0.0)


def test_oracle_noise_delay_and_dropout() -> None:
    def truth(t: float) -> dict[str, dict[str, np.ndarray]]:
        return {"partner": {"head": np.array([-1.0, 0.0, t]), "left_hand": np.zeros(3)}}

    exact = OracleSkeletons(truth)
    sk = exact.skeletons(0.5)[0]
    np.testing.assert_allclose(sk.parts["head"][0], [-1.0, 0.0, 0.5])
    assert sk.source == "oracle" and sk.person == "partner"
    late = OracleSkeletons(truth, OracleConfig(delay_s=0.1))
    assert late.skeletons(0.5)[0].parts["head"][0][2] == pytest.approx(0.4)
    noisy = OracleSkeletons(truth, OracleConfig(noise_m=0.01, seed=1))
    err = [noisy.skeletons(0.5)[0].parts["head"][0][2] - 0.5 for _ in range(400)]
    assert np.std(err) == pytest.approx(0.01, rel=0.15)
    drop = OracleSkeletons(truth, OracleConfig(dropout=0.5, seed=2))
    n = sum(len(s.parts) for _ in range(200) for s in drop.skeletons(0.5))
    assert 150 < n < 250
    pushed = OracleSkeletons(config=OracleConfig(delay_s=0.05))
    pushed.set_truth({"p": {"head": [0, 0, 1.0]}}, 0.0)
    pushed.set_truth({"p": {"head": [0, 0, 2.0]}}, 0.1)
    assert pushed.skeletons(0.12)[0].parts["head"][0][2] == pytest.approx(1.0)
    assert pushed.skeletons(0.16)[0].parts["head"][0][2] == pytest.approx(2.0)
    with pytest.raises(ConfigurationError, match="before"):
        pushed.set_truth({"p": {}}, 0.05)
    with pytest.raises(ConfigurationError, match="dropout"):
        OracleConfig(dropout=2.0)
