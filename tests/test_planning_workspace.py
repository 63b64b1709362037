"""ESTIMATE-WORKSPACE and the control points (hand, forearm midpoint, elbow)."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.planning import WorkspaceError, control_points, estimate_workspace, load_workspace
from pps_bt.planning.workspace import _cache_path


@pytest.fixture(scope="module")
def arm():
    return control_points("right", True)


@pytest.fixture(scope="module")
def workspace():
    return estimate_workspace()


def test_cache_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv("PPS_BT_CACHE", str(tmp_path))
    ws = estimate_workspace(samples=3000, resolution_m=0.05, seed=3)
    path = _cache_path("right", True, 3000, 0.05, 3)
    assert path.parent == tmp_path and path.is_file()
    again = estimate_workspace(samples=3000, resolution_m=0.05, seed=3)
    assert again.build_time_s == ws.build_time_s  # read back, not rebuilt
    for name in ("hand", "mp", "manipulability", "origin_m"):
        assert np.array_equal(getattr(ws, name), getattr(again, name))
    assert ws.hand.sum() > 0 and ws.mp.sum() > 0
    path.write_bytes(b"not a numpy file")
    with pytest.raises(WorkspaceError, match="delete it"):
        load_workspace(path)


def test_bad_settings_raise():
    with pytest.raises(WorkspaceError):
        estimate_workspace(resolution_m=0.0, use_cache=False)
    with pytest.raises(WorkspaceError):
        estimate_workspace(samples=10, use_cache=False)


def test_fk_samples_fall_in_the_maps(workspace, arm):
    rng = np.random.default_rng(7)
    hand_in = mp_in = 0
    n = 300
    for _ in range(n):
        p = arm.positions(rng.uniform(arm.lower, arm.upper))
        hand_in += workspace.reachable(p["hand"], "hand")
        mp_in += workspace.reachable(p["mp"], "mp")
    assert hand_in / n > 0.97
    assert mp_in / n > 0.97
    assert not workspace.reachable(np.array([-2.0, 0.0, 0.0]))
    assert not workspace.reachable(np.array([np.nan, 0.0, 0.0]))
    member = workspace.membership("hand")
    for p in rng.uniform(*workspace.bounds_m, size=(200, 3)):
        assert member(*p) == workspace.reachable(p)


def test_manipulability_is_zero_outside_and_positive_inside(workspace):
    assert np.all(workspace.manipulability[~workspace.hand] == 0.0)
    assert float(workspace.manipulability.max()) > 0.0


def test_control_point_geometry_is_rigid(arm):
    geo = arm.geometry
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = rng.uniform(arm.lower, arm.upper)
        p = arm.positions(q)
        assert np.linalg.norm(p["elbow"] - p["wrist"]) == pytest.approx(geo.forearm_m, abs=5e-4)
        assert np.allclose(p["mp"], 0.5 * (p["elbow"] + p["wrist"]))
        assert np.linalg.norm(p["elbow"] - p["shoulder"]) == pytest.approx(
            geo.upper_arm_m, abs=1e-3
        )
        q[-3:] = 0.0  # straight wrist: EE, MP, elbow distances are the model's
        p = arm.positions(q)
        assert np.linalg.norm(p["mp"] - p["hand"]) == pytest.approx(geo.ee_to_mp_m, abs=1e-9)
        assert np.allclose(geo.elbow_from(p["hand"], p["mp"]), p["elbow"], atol=0.03)
    assert 0.13 < geo.forearm_m < 0.16  # iCub forearm, elbow to wrist
    assert 0.14 < geo.upper_arm_m < 0.17


def test_elbow_centre_is_on_both_elbow_axes(arm):
    # moving the elbow joint or the forearm pronation must not move the elbow centre
    q = arm.home()
    p0 = arm.positions(q)["elbow"]
    for joint in ("r_elbow", "r_wrist_prosup"):
        k = arm.joint_names.index(joint)
        q2 = q.copy()
        q2[k] = np.clip(q2[k] + 0.3, arm.lower[k], arm.upper[k])
        assert np.allclose(arm.positions(q2)["elbow"], p0, atol=1e-9)


def test_hand_jacobian_matches_finite_differences(arm):
    q = arm.home()
    J = arm.hand_jacobian(q)
    eps = 1e-6
    for k in range(arm.dof):
        dq = np.zeros(arm.dof)
        dq[k] = eps
        fd = (arm.positions(q + dq)["hand"] - arm.positions(q - dq)["hand"]) / (2 * eps)
        assert np.allclose(J[:, k], fd, atol=1e-6)


def test_unwritable_cache_only_warns(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("PPS_BT_CACHE", str(blocker / "cache"))
    with pytest.warns(UserWarning, match="PPS_BT_CACHE"):
        ws = estimate_workspace(samples=2000, resolution_m=0.05, seed=1)
    assert ws.hand.any()
