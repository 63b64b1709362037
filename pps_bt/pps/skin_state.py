"""The skin posed in the robot root frame for one period.

Taxels ride on their links: given each link's pose in the root frame, ``T_root_link``,
the taxel positions and normals follow by one rigid transform per taxel. The poses come
from the robot's kinematics, :func:`pps_bt.pps.link_poses.link_poses` (pinocchio, from
joint positions), or straight from the simulator: the MuJoCo body frames of
:func:`pps_bt.robot.robot_spec` are the URDF link frames of the moving links.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from pps_bt.pps.errors import LinkPoseError
from pps_bt.pps.skin_layout import SkinLayout

__all__ = ["SkinState", "pose_skin", "stack_link_poses"]

ORTHO_TOL = 1e-6  # largest |R Rᵀ - I| (Frobenius, all links together) of a rigid pose
_EYE = np.eye(3)


def stack_link_poses(T_root_link: Mapping[str, np.ndarray], links: tuple[str, ...]) -> np.ndarray:
    """(L, 4, 4) array of the poses of ``links``, validated.

    Raises:
        LinkPoseError: a link is missing, a pose is not (4, 4), not finite, or its
            rotation part is not orthonormal.
    """
    T = _stack(T_root_link, links)
    if not math.isfinite(float(T.sum())):
        raise _pose_error(T, links)
    return T


def _stack(T_root_link: Mapping[str, np.ndarray], links: tuple[str, ...]) -> np.ndarray:
    """Stacked poses with shape and rotation checked; finiteness of the translation is
    left to the caller (a NaN rotation fails the rotation check)."""
    T = gather_link_poses(T_root_link, links)
    R = T[:, :3, :3]
    err = (R @ R.transpose(0, 2, 1) - _EYE).ravel()
    if not float(err @ err) <= ORTHO_TOL**2:  # also False for NaN
        raise _pose_error(T, links)
    return T


def gather_link_poses(T_root_link: Mapping[str, np.ndarray], links: tuple[str, ...]
                      ) -> np.ndarray:
    """(L, 4, 4) float array of the poses of ``links``, shape checked only (the compiled
    backend checks finiteness and rotations itself, see :mod:`pps_bt.pps.compiled`)."""
    try:
        T = np.array([T_root_link[name] for name in links], dtype=float)
    except KeyError as exc:
        raise LinkPoseError(
            f"no pose for link {exc.args[0]!r}; T_root_link must hold every skin link: "
            f"{list(links)} (have {sorted(T_root_link)})"
        ) from None
    except (TypeError, ValueError) as exc:
        raise LinkPoseError(f"link poses must be (4, 4) arrays: {exc}") from exc
    if T.shape != (len(links), 4, 4):
        raise LinkPoseError(f"link poses must be (4, 4) arrays, got stacked shape {T.shape}")
    return T


def pose_error(T: np.ndarray, links: tuple[str, ...]) -> LinkPoseError:
    """The error naming the links of ``T`` (L, 4, 4) that are not finite rigid transforms."""
    return _pose_error(T, links)


def _pose_error(T: np.ndarray, links: tuple[str, ...]) -> LinkPoseError:
    bad = [name for name, Ti in zip(links, T, strict=True)
           if not np.isfinite(Ti).all()
           or np.abs(Ti[:3, :3].T @ Ti[:3, :3] - np.eye(3)).max() > ORTHO_TOL]
    return LinkPoseError(
        f"pose of {bad} is not a finite rigid transform (NaN/inf, or a rotation that is "
        "not orthonormal); check the kinematics feeding PPS"
    )


@dataclass(frozen=True, eq=False)
class SkinState:
    """Taxel positions and normals in the robot root frame at one instant.

    Attributes:
        layout: the skin layout the rows follow.
        features: (N, 9) rows ``[p, n, |p|², n·p, 1]`` of every taxel (p position [m],
            n unit outward normal, robot root frame), what the evaluator multiplies with.
        p_root: (N, 3) taxel positions [m] (a view of ``features``).
        n_root: (N, 3) unit outward normals (a view of ``features``).
    """

    layout: SkinLayout
    features: np.ndarray = field(repr=False)
    p_root: np.ndarray = field(init=False, repr=False)
    n_root: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.layout)
        f = np.asarray(self.features, dtype=float)
        if f.shape != (n, 9) or not np.isfinite(f).all():
            raise LinkPoseError(f"skin features must be finite ({n}, 9), got {f.shape}")
        if f.flags.writeable:
            f = f.copy()
            f.setflags(write=False)
        object.__setattr__(self, "features", f)
        object.__setattr__(self, "p_root", f[:, 0:3])
        object.__setattr__(self, "n_root", f[:, 3:6])

    @classmethod
    def from_arrays(cls, p_root: np.ndarray, n_root: np.ndarray, layout: SkinLayout | None = None
                    ) -> SkinState:
        """A skin state from (N, 3) positions [m] and unit normals in the root frame."""
        layout = layout or SkinLayout.default()
        p = np.asarray(p_root, dtype=float)
        nn = np.asarray(n_root, dtype=float)
        if p.shape != (len(layout), 3) or nn.shape != p.shape:
            raise LinkPoseError(f"p_root and n_root must be ({len(layout)}, 3), got {p.shape}, "
                                f"{nn.shape}")
        ones = np.ones((p.shape[0], 1))
        return cls(layout, np.hstack([p, nn, np.einsum("ij,ij->i", p, p)[:, None],
                                      np.einsum("ij,ij->i", nn, p)[:, None], ones]))


def pose_skin(T_root_link: Mapping[str, np.ndarray], layout: SkinLayout | None = None) -> SkinState:
    """Place every taxel of ``layout`` in the root frame.

    For a taxel at ``p_l`` with normal ``n_l`` on a link at ``(R, t)``, the features are
    ``p = R p_l + t``, ``n = R n_l``, ``|p|² = |p_l|² + 2 p_l·Rᵀt + |t|²`` and
    ``n·p = n_l·p_l + n_l·Rᵀt``: linear in ``[p_l, 1, n_l]``, so one (N, 7L) @ (7L, 9)
    product plus constants gives them all.

    Args:
        T_root_link: link name (``"r_hand"``, ``"r_forearm"``, ...) -> (4, 4) pose of
            that link in the robot root frame [m]; extra links are ignored.
        layout: the skin; :meth:`SkinLayout.default` (58 taxels) if ``None``.
    """
    layout = layout or SkinLayout.default()
    T = _stack(T_root_link, layout.links)
    L = T.shape[0]
    # per link [T (16, row-major), R^T t, |t|²]; t^T [R | t] = [(R^T t)^T, |t|²]
    v = np.concatenate([T.reshape(L, 16), (T[:, None, :3, 3] @ T[:, :3, :]).reshape(L, 4)],
                       axis=1)
    features = layout.pose_rows @ (v @ _POSE_MAP).reshape(-1, 9)
    features += layout.pose_const
    if not math.isfinite(float(features.sum())):  # a NaN or inf translation
        raise _pose_error(T, layout.links)
    features.setflags(write=False)
    # built from validated poses: finite and of the right shape by construction
    state = object.__new__(SkinState)
    state.__dict__.update(layout=layout, features=features, p_root=features[:, 0:3],
                          n_root=features[:, 3:6])
    return state


def _pose_map() -> np.ndarray:
    """(20, 63) linear map from ``[T (16, row-major), R^T t (3), |t|² (1)]`` of a link to
    its (7, 9) block of :func:`pose_skin`'s product (rows ``[p_l, 1, n_l]``, columns
    ``[p, n, |p|² - |p_l|², n·p - n_l·p_l, 1]``); T's last row is not used."""
    m = np.zeros((20, 7, 9))
    for i in range(3):
        for j in range(3):
            m[4 * i + j, j, i] = 1.0  # p_i += R_ij p_l,j
            m[4 * i + j, 4 + j, 3 + i] = 1.0  # n_i += R_ij n_l,j
        m[4 * i + 3, 3, i] = 1.0  # p_i += t_i
        m[16 + i, i, 6] = 2.0  # |p|² += 2 p_l·R^T t
        m[16 + i, 4 + i, 7] = 1.0  # n·p += n_l·R^T t
    m[19, 3, 6] = 1.0  # |p|² += |t|²
    return m.reshape(20, 63)


_POSE_MAP = _pose_map()
