"""The compiled (numba) backend against the NumPy reference, its inputs, its cache."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pps_bt.experiments.bench_pps import loop_evaluate, random_scene
from pps_bt.kernels import pps as pps_kernel
from pps_bt.pps import (
    LinkKinematics,
    LinkPoseError,
    PeripersonalSpace,
    PPSValueError,
    ReceptiveField,
    SkinState,
    Stimulus,
    StimulusError,
    aggregate,
)
from pps_bt.pps.compiled import pack_model

TOL = 1e-12
ELBOW_BENT = {"r_elbow": 1.0, "l_elbow": 1.0, "r_shoulder_pitch": -0.5, "l_shoulder_pitch": -0.5}
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def kin() -> LinkKinematics:
    return LinkKinematics()


@pytest.fixture(scope="module")
def both() -> tuple[PeripersonalSpace, PeripersonalSpace]:
    return PeripersonalSpace(backend="numba"), PeripersonalSpace(backend="numpy")


@pytest.fixture(scope="module")
def poses(kin):
    return kin.poses(ELBOW_BENT)


def assert_same_state(fast, ref) -> None:
    """Activations, pair activations, posed skin and points agree to TOL."""
    np.testing.assert_allclose(fast.skin.features, ref.skin.features, rtol=0, atol=TOL)
    np.testing.assert_allclose(fast.taxel_activation, ref.taxel_activation, rtol=0, atol=TOL)
    assert fast.pair_activation.shape == ref.pair_activation.shape
    np.testing.assert_allclose(fast.pair_activation, ref.pair_activation, rtol=0, atol=TOL)
    assert fast.stimulus_names == ref.stimulus_names
    np.testing.assert_array_equal(fast.taxel_stimulus, ref.taxel_stimulus)
    assert [(p.side, p.part, p.link, p.tactile) for p in fast.points] == [
        (p.side, p.part, p.link, p.tactile) for p in ref.points]
    for got, want in zip(fast.points, ref.points, strict=True):
        np.testing.assert_allclose(got.p_root, want.p_root, rtol=0, atol=TOL)
        np.testing.assert_allclose(got.n_root, want.n_root, rtol=0, atol=TOL)
        assert abs(got.activation - want.activation) <= TOL
        assert not got.p_root.flags.writeable and not got.n_root.flags.writeable
    assert not fast.taxel_activation.flags.writeable
    assert not fast.pair_activation.flags.writeable
    assert not fast.skin.features.flags.writeable


def test_default_backend_is_numba_and_unknown_raises():
    assert PeripersonalSpace().backend == "numba"
    assert PeripersonalSpace(backend="numpy").backend == "numpy"
    with pytest.raises(PPSValueError, match="'cuda'"):
        PeripersonalSpace(backend="cuda")


def test_random_scenes_agree(both, kin):
    fast, ref = both
    rng = np.random.default_rng(2024)
    active_pairs = 0
    points = 0
    for _ in range(40):
        n_stimuli = int(rng.choice([0, 1, 2, 5, 15, 40, 100]))
        T, stimuli = random_scene(rng, kin, n_stimuli)
        a, b = fast.evaluate(T, stimuli), ref.evaluate(T, stimuli)
        assert_same_state(a, b)
        active_pairs += int((b.pair_activation > 0).sum())
        points += len(b.points)
    # the scenes exercise the interesting part: many active pairs and points
    assert active_pairs > 500 and points > 40


def test_both_backends_equal_the_per_pair_loop(both, kin):
    fast, _ = both
    rng = np.random.default_rng(9)
    for n_stimuli in (1, 15, 60):
        T, stimuli = random_scene(rng, kin, n_stimuli)
        state = fast.evaluate(T, stimuli)
        acts, points = loop_evaluate(T, stimuli, fast.rf, fast.threshold)
        np.testing.assert_allclose(state.taxel_activation, acts, rtol=0, atol=TOL)
        assert [(p.side, p.part) for p in state.points] == [(s, q) for s, q, *_ in points]


def test_evaluate_skin_and_pair_activations_agree(both, kin):
    fast, ref = both
    rng = np.random.default_rng(4)
    T, stimuli = random_scene(rng, kin, 25)
    skin = ref.pose(T)
    np.testing.assert_allclose(fast.pose(T).features, skin.features, rtol=0, atol=TOL)
    assert_same_state(fast.evaluate_skin(skin, stimuli), ref.evaluate_skin(skin, stimuli))
    np.testing.assert_allclose(fast.pair_activations(skin, stimuli),
                               ref.pair_activations(skin, stimuli), rtol=0, atol=TOL)
    # a skin that no kinematics produced (random points and normals) works the same
    p = rng.normal(0.0, 0.3, (58, 3))
    n = rng.normal(size=(58, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    free = SkinState.from_arrays(p, n)
    assert_same_state(fast.evaluate_skin(free, stimuli), ref.evaluate_skin(free, stimuli))


def test_no_stimuli(both, poses):
    fast, ref = both
    a, b = fast.evaluate(poses, []), ref.evaluate(poses, [])
    assert_same_state(a, b)
    assert a.points == () and a.pair_activation.shape == (0, 58)
    assert (a.taxel_stimulus == -1).all() and float(a.taxel_activation.max()) == 0.0


def test_stimuli_outside_every_sector(both, poses):
    fast, ref = both
    skin = ref.pose(poses)
    far = [Stimulus(f"far{k}", skin.p_root.mean(axis=0) + d, 0.1, 1.0, False)
           for k, d in enumerate(np.eye(3) * 3.0)]
    # straight behind each of the first taxels, beyond the apex: outside its own sector
    behind = [Stimulus(f"behind{i}", skin.p_root[i] - 0.3 * skin.n_root[i], 0.0, 0.0, False)
              for i in range(3)]
    for stimuli in (far, behind):
        a, b = fast.evaluate(poses, stimuli), ref.evaluate(poses, stimuli)
        assert_same_state(a, b)
    a = fast.evaluate(poses, far)
    assert float(a.pair_activation.max()) == 0.0 and a.points == ()
    pair = fast.pair_activations(skin, behind)
    assert all(pair[i, i] == 0.0 for i in range(3))


def test_contactable_hand_at_minus_one_and_head_beside_it(both, poses):
    fast, ref = both
    skin = ref.pose(poses)
    i = ref.layout.index("r_palm_1")
    hand = Stimulus("partner/right_hand", skin.p_root[i] + 0.08 * skin.n_root[i], 0.035, -1.0,
                    True)
    side = np.cross(skin.n_root[i], [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    head = Stimulus("partner/head", hand.p_root + 0.15 * skin.n_root[i] + 0.05 * side, 0.10,
                    1.0, False)
    alone = fast.evaluate(poses, [hand])
    assert_same_state(alone, ref.evaluate(poses, [hand]))
    assert float(alone.taxel_activation.max()) == 0.0 and alone.points == ()
    with_head = fast.evaluate(poses, [hand, head])
    assert_same_state(with_head, ref.evaluate(poses, [hand, head]))
    point = with_head.point("right", "hand")
    assert point is not None and point.activation > 0.5


@pytest.mark.parametrize("radius", [0.0, 0.035, 0.05])
def test_stimuli_exactly_on_taxels_and_at_round_heights(both, poses, radius):
    """On a taxel (distance 0, or minus the radius) and at 0.1 m along its normal the
    computed distance is a round number up to rounding; both backends must read the
    same table value there."""
    fast, ref = both
    skin = ref.pose(poses)
    on = [Stimulus(f"on{i}", skin.p_root[i], radius, 0.0, False) for i in range(58)]
    up = [Stimulus(f"up{i}", skin.p_root[i] + 0.1 * skin.n_root[i], radius, 0.5, False)
          for i in range(58)]
    for stimuli in (on, up):
        a, b = fast.evaluate(poses, stimuli), ref.evaluate(poses, stimuli)
        assert_same_state(a, b)
        own = np.diag(a.pair_activation)
        assert float(own.min()) > 0.0  # each taxel sees the stimulus on it
        # every taxel reads the same grid value for the same distance
        np.testing.assert_allclose(own, own[0], rtol=0, atol=TOL)
    d = -radius  # the point nearest the skin lies radius behind it (0.05: the range start)
    expected = float(ReceptiveField.uniform().activation(d))
    assert np.diag(fast.evaluate(poses, on).pair_activation) == pytest.approx(expected, abs=TOL)


def test_nan_is_rejected_before_the_kernel(both, poses, monkeypatch):
    fast, ref = both

    def must_not_run(*args):
        raise AssertionError("a kernel ran on bad input")

    monkeypatch.setattr(pps_kernel, "evaluate", must_not_run)
    monkeypatch.setattr(pps_kernel, "pose", must_not_run)
    with pytest.raises(StimulusError, match="finite"):
        Stimulus("ghost", (math.nan, 0.0, 0.0), 0.05, 0.0, False)
    for link in ("l_forearm", "r_hand"):
        for row, col in ((0, 3), (1, 1)):
            bad = dict(poses)
            bad[link] = poses[link].copy()
            bad[link][row, col] = math.nan
            for pps in (fast, ref):
                with pytest.raises(LinkPoseError, match=link):
                    pps.evaluate(bad, [])
                with pytest.raises(LinkPoseError, match=link):
                    pps.pose(bad)
    with pytest.raises(LinkPoseError, match="r_hand"):
        fast.evaluate({k: v for k, v in poses.items() if k != "r_hand"}, [])
    with pytest.raises(StimulusError):
        fast.evaluate(poses, [(0.0, 0.0, 0.0)])  # type: ignore[list-item]


def test_non_rigid_pose_rejected_by_both(both, poses):
    for pps in both:
        sheared = dict(poses)
        sheared["r_forearm"] = poses["r_forearm"].copy()
        sheared["r_forearm"][:3, :3] *= 1.1
        with pytest.raises(LinkPoseError, match="r_forearm"):
            pps.evaluate(sheared, [])
        with pytest.raises(LinkPoseError, match="r_forearm"):
            pps.pose(sheared)


def test_learned_and_time_to_contact_fields_agree(kin):
    rng = np.random.default_rng(12)
    learned = ReceptiveField.uniform().with_samples(rng.uniform(-0.05, 0.45, 500),
                                                    rng.uniform(size=500) < 0.4)
    pos = np.outer(np.array(ReceptiveField.uniform().positive) + 50, np.linspace(1.0, 0.05, 10))
    ttc = ReceptiveField(pos, np.full((20, 10), 100.0), ttc_range_s=(0.0, 3.0))
    for rf in (learned, ttc):
        fast, ref = PeripersonalSpace(rf), PeripersonalSpace(rf, backend="numpy")
        moving_pairs = 0
        for _ in range(8):
            T, stimuli = random_scene(rng, kin, 20)
            # half of them with a known velocity (some towards the arms, some away)
            stimuli = [Stimulus(s.name, s.p_root, s.radius, s.valence, s.contactable,
                                v_root=rng.normal(0.0, 0.5, 3)) if k % 2 else s
                       for k, s in enumerate(stimuli)]
            a, b = fast.evaluate(T, stimuli), ref.evaluate(T, stimuli)
            assert_same_state(a, b)
            moving_pairs += int((b.pair_activation[1::2] > 0).sum())
        assert moving_pairs > 20


def test_aggregation_agrees(both, kin):
    fast, _ = both
    compiled = fast._compiled
    assert compiled is not None
    rng = np.random.default_rng(21)
    layout = fast.layout
    forearm = np.flatnonzero(layout.part_index == layout.part("left", "forearm"))
    for trial in range(30):
        T, _ = random_scene(rng, kin, 0)
        skin = fast.pose(T)
        a = rng.uniform(0.0, 1.0, 58) * (rng.uniform(size=58) < 0.5)
        if trial == 0:
            a[:] = 0.2  # at the threshold: nothing counts
        if trial == 1:  # opposite normals with equal weight: the fallback normal
            p = rng.normal(size=(58, 3))
            n = rng.normal(size=(58, 3))
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            n[forearm[1]] = -n[forearm[0]]
            skin = SkinState.from_arrays(p, n, layout)
            a = np.zeros(58)
            a[forearm[:2]] = 0.6
        got, want = compiled.aggregate(skin, a), aggregate(skin, a, fast.threshold)
        assert [(p.side, p.part, p.link) for p in got] == [(p.side, p.part, p.link) for p in want]
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g.p_root, w.p_root, rtol=0, atol=TOL)
            np.testing.assert_allclose(g.n_root, w.n_root, rtol=0, atol=TOL)
            assert abs(g.activation - w.activation) <= TOL
        if trial == 0:
            assert got == ()
        if trial == 1:
            assert len(got) == 1 and abs(float(np.linalg.norm(got[0].n_root)) - 1.0) < 1e-12


def test_kernels_never_compile_mid_loop():
    """Compiled for one signature at import: other argument types raise instead of
    triggering a compilation."""
    from pps_bt.kernels import control as control_kernel

    model = pack_model(ReceptiveField.uniform(), PeripersonalSpace().layout, 0.2)
    for dispatcher in (pps_kernel.evaluate, pps_kernel.pose, pps_kernel.evaluate_posed,
                       pps_kernel.aggregate, pps_kernel.touch, pps_kernel.evaluate_frames,
                       pps_kernel.evaluate_points, control_kernel.qp, control_kernel.bounds,
                       control_kernel.pack_points, control_kernel.configuration,
                       control_kernel.daqp_inputs, control_kernel.box_violation):
        assert len(dispatcher.signatures) == 1
    with pytest.raises(TypeError):
        pps_kernel.evaluate(np.zeros((4, 4, 4), dtype=np.float32), np.zeros((1, 20)), model)
    with pytest.raises(TypeError):
        pps_kernel.pose(np.zeros((4, 4, 4)), model.astype(np.float32))


def test_the_kernels_are_cached_on_disk():
    """Every kernel of the package is in the project's numba cache (so a fresh process
    loads instead of compiling; the mechanism itself: the fresh-process test below)."""
    from pps_bt import kernels

    where = kernels.cache_dir()
    if kernels.project_cache_dir() is None:  # no project cache: numba's own place or none
        assert where is None or "__pycache__" in where
        return
    assert where is not None
    names = {p.name.split(".")[0] + "." + p.name.split(".")[1] for p in Path(where).glob("*.nbi")}
    for module in ("pps", "control"):
        assert any(n.startswith(f"{module}.") for n in names), (module, sorted(names))


_CHILD = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    from pps_bt.kernels import cache_dir
    import tiny_kernel
    fallback = {}
    exec("def twice(x):\\n    return 2.0 * x\\n", fallback)  # no source file: no cache
    from pps_bt.kernels import compile_kernel
    from pps_bt.kernels.compile import F1
    uncached = compile_kernel(fallback["twice"], [(F1,)])
    import numpy as np
    print(json.dumps({"cache_dir": tiny_kernel.WHERE, "value": float(tiny_kernel.thrice(2.0)),
                      "hits": sum(tiny_kernel.thrice.stats.cache_hits.values()),
                      "fallback": float(uncached(np.ones(2))[1]),
                      "after_fallback": cache_dir()}))
""")

_TINY = textwrap.dedent("""
    from numba import types
    from pps_bt.kernels import cache_dir, compile_kernel

    def _thrice(x):
        return 3.0 * x

    thrice = compile_kernel(_thrice, [(types.float64,)])
    WHERE = cache_dir()
""")


def _child(env_cache: str, module_dir: Path) -> dict[str, object]:
    import json

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PPS_BT_CACHE"] = env_cache
    env["OMP_NUM_THREADS"] = "1"
    done = subprocess.run([sys.executable, "-c", _CHILD, str(module_dir)], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    result: dict[str, object] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def test_compile_then_load_from_the_cache_in_fresh_processes(tmp_path):
    """compile_kernel's cache, on a one-line kernel: a cold process compiles and writes
    the index under $PPS_BT_CACHE, the next one loads it; an unusable location or a
    function without a source file still compiles (uncached)."""
    module_dir = tmp_path / "mod"
    module_dir.mkdir()
    (module_dir / "tiny_kernel.py").write_text(_TINY)
    cold = _child(str(tmp_path / "cache"), module_dir)
    assert str(cold["cache_dir"]).startswith(str(tmp_path / "cache" / "numba"))
    assert cold["hits"] == 0 and cold["value"] == 6.0
    assert any((tmp_path / "cache" / "numba").rglob("tiny_kernel*.nbi"))
    assert cold["fallback"] == 2.0 and cold["after_fallback"] is None
    warm = _child(str(tmp_path / "cache"), module_dir)
    assert warm["hits"] == 1 and warm["value"] == 6.0
    (tmp_path / "file").write_text("not a directory")
    blocked = _child(str(tmp_path / "file" / "cache"), module_dir)
    assert blocked["value"] == 6.0  # numba's own place (next to the source) or none
    assert not str(blocked["cache_dir"] or "").startswith(str(tmp_path / "file"))
