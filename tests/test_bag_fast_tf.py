"""The recorder's direct TF encoding gives the bytes rosbags' serialiser gives (same
message decoded back), and its quaternions are scipy's within 1e-12."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from pps_bt.bags import typestore
from pps_bt.bags.fast_tf import TFEncoder, quat_xyzw


def test_quaternions_match_scipy_including_near_identity_and_half_turns() -> None:
    rng = np.random.default_rng(3)
    R = Rotation.random(500, random_state=4)
    special = Rotation.from_rotvec([[1e-9, 0, 0], [np.pi, 0, 0], [0, np.pi - 1e-7, 0],
                                    [0, 0, 0], *rng.normal(size=(5, 3))])
    for rot in (R, special):
        q = quat_xyzw(rot.as_matrix())
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0) and (q[:, 3] >= 0).all()
        back = Rotation.from_quat(q).as_matrix()
        assert np.abs(back - rot.as_matrix()).max() < 1e-12


def test_encoded_tf_decodes_to_the_same_message_as_rosbags_serialises() -> None:
    store = typestore()
    rng = np.random.default_rng(5)
    names = ("torso_1", "r_hand_dh", "a_longer_link_name_7")
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, :3, :3] = Rotation.random(3, random_state=6).as_matrix()
    T[:, :3, 3] = rng.normal(size=(3, 3))
    ns = 12_345_678_901
    data = TFEncoder("root_link", names).encode(ns, T)
    msg = store.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
    assert [t.child_frame_id for t in msg.transforms] == list(names)
    for t, pose in zip(msg.transforms, T, strict=True):
        assert (t.header.stamp.sec, t.header.stamp.nanosec) == (12, 345_678_901)
        assert t.header.frame_id == "root_link"
        p, q = t.transform.translation, t.transform.rotation
        assert np.allclose([p.x, p.y, p.z], pose[:3, 3], atol=0)
        assert np.abs(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
                      - pose[:3, :3]).max() < 1e-12
    again = store.serialize_cdr(msg, "tf2_msgs/msg/TFMessage")
    assert bytes(again) == data  # byte for byte what rosbags writes


def test_a_batch_encodes_each_message_as_one_at_a_time_and_from_parts() -> None:
    rng = np.random.default_rng(8)
    names = ("root", "r_elbow", "l_hand_dh", "x")
    m = 7
    T = np.tile(np.eye(4), (m, len(names), 1, 1))
    T[:, :, :3, :3] = Rotation.random(m * len(names), random_state=9).as_matrix().reshape(
        m, len(names), 3, 3)
    T[:, :, :3, 3] = rng.normal(size=(m, len(names), 3))
    times = [int(t) for t in rng.integers(0, 10**12, size=m)]
    enc = TFEncoder("root_link", names)
    one_by_one = [enc.encode(t, pose) for t, pose in zip(times, T, strict=True)]
    assert enc.encode_many(times, T) == one_by_one
    parts = enc.encode_parts(times, T[:, :, :3, 3], T[:, :, :3, :3].reshape(m, -1, 9))
    assert parts == one_by_one
    decoded = [enc.decode(d) for d in parts]
    assert [d[0] for d in decoded if d is not None] == times
