"""The learned perception measured on held-out simulated data (merged into
``pps-bt bench perception`` with the prefix ``learned_``).

* **2D keypoints**: a test set rendered like the training set
  (:func:`~pps_bt.experiments.keypoint_dataset.keypoint_frames`) but from other seeds:
  other partners (heights, proportions), textures, poses and views. PCK at 5 and 10 px
  and the median error [px] over the visible keypoints, for the shipped network
  (:class:`~pps_bt.perception.learned.detector.LearnedKeypoints`) and, as the baseline,
  the stand-in detector's noise model (1.5 px) on the same keypoints; inference time per
  320 x 240 frame (ONNX Runtime, one thread, preprocessing and decoding included); of the
  keypoints the detector would hand the lifting, how many are wrong and how
  (:func:`wrong_keypoints`: out of view, hidden in view, far off, left and right swapped).
* **3D through the whole pipeline**: the bench's seeded scenes
  (:func:`~pps_bt.experiments.bench_perception.evaluate_scenes`) with the learned
  detector in the node, on the renderer's depth and on the depth camera: the OPC's body
  parts against the ground truth (overall and per part), recall and false parts, and the
  pipeline's frames per second.
* **Objects**: prop crops rendered from other seeds than the recogniser's training
  (:func:`~pps_bt.experiments.keypoint_dataset.object_crops`): top-1 of the shipped
  recogniser, then the box (the class the embedding never saw) forgotten and taught
  again from 5 crops of a fresh scene: its top-1 and everyone's after teaching.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

__all__ = ["measure_learned", "keypoint_test_set", "object_test_set", "wrong_keypoints"]

_KP_TEST_SEED = 7_000_000
_OBJ_TEST_SEED = 8_000_000
_TEACH_SEED = 9_000_000


def keypoint_test_set(n: int, seed: int, frames_per_world: int = 20
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``images, uv, vis`` of ``n`` held-out frames (seeds apart from any training set's)."""
    from pps_bt.experiments.keypoint_dataset import keypoint_frames

    recs = [r for r in keypoint_frames(n, _KP_TEST_SEED + seed, frames_per_world,
                                       progress=False) if "image" in r]
    return (np.stack([r["image"] for r in recs]), np.stack([r["uv"] for r in recs]),
            np.stack([r["vis"] for r in recs]))


def object_test_set(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """``crops, labels, classes`` of ``n`` held-out prop crops."""
    from pps_bt.experiments.keypoint_dataset import object_crops
    from pps_bt.sim.props import PROPS

    recs = [r for r in object_crops(n, seed, progress=False) if "crop" in r]
    return (np.stack([r["crop"] for r in recs]), np.array([r["label"] for r in recs]),
            tuple(sorted(PROPS)))


def wrong_keypoints(pred: np.ndarray, conf: np.ndarray, uv: np.ndarray, vis: np.ndarray,
                    edge_margin_px: float, threshold: float = 0.7,
                    image_size: tuple[int, int] = (320, 240)) -> dict[str, float]:
    """What the detector would hand the lifting (``conf >= threshold``, at least
    ``edge_margin_px`` inside the image) and how much of it is wrong: out of view in
    truth, hidden in view (``vis == 0``), more than 20 px from the truth, or swapped
    (nearer the other side's truth than its own by 10 px or more). ``pred``, ``uv``
    (N, K, 2) [px], ``conf``, ``vis`` (N, K)."""
    from pps_bt.perception.keypoints import within_image
    from pps_bt.perception.learned.keypoint_net import FLIP_PAIRS

    reported = (conf >= threshold) & within_image(pred, image_size, edge_margin_px)
    inside = within_image(uv, image_size)
    err = np.linalg.norm(pred - uv, axis=-1)
    other = np.arange(uv.shape[1])
    for a, b in FLIP_PAIRS:
        other[a], other[b] = b, a
    err_other = np.linalg.norm(pred - uv[:, other], axis=-1)
    swapped = (other != np.arange(uv.shape[1]))[None] & (err_other + 10.0 <= err)
    seen = inside & (vis > 0)
    counts = {"out_of_view": reported & ~inside, "hidden": reported & inside & (vis == 0),
              "far": reported & seen & (err > 20.0) & ~swapped,
              "swapped": reported & seen & swapped}
    out = {f"keypoints_wrong_{k}_count": float(v.sum()) for k, v in counts.items()}
    out["keypoints_reported_count"] = float(reported.sum())
    out["keypoints_wrong_count"] = float(sum(v.sum() for v in counts.values()))
    out["keypoints_wrong_pct"] = 100.0 * out["keypoints_wrong_count"] / max(
        out["keypoints_reported_count"], 1.0)
    out["keypoints_edge_margin_px"] = float(edge_margin_px)
    return out


def _keypoints(quick: bool, seed: int) -> tuple[dict[str, float], dict[str, float]]:
    from pps_bt.perception.learned.detector import LearnedKeypoints
    from pps_bt.perception.learned.keypoint_net import pck

    n = 60 if quick else 300
    images, uv, vis = keypoint_test_set(n, seed)
    det = LearnedKeypoints(threads=1)
    for im in images[:3]:
        det.keypoints(im)                      # warm up
    times, preds, confs = [], [], []
    for im in images:
        t0 = time.perf_counter()
        p, c = det.keypoints(im)
        times.append(time.perf_counter() - t0)
        preds.append(p)
        confs.append(c)
    pred, conf = np.stack(preds), np.stack(confs)
    got = pck(pred, uv, vis)
    lifted = pck(pred, uv, vis, conf, 0.7)
    metrics = {"keypoints_pck5_pct": got["pck5_pct"], "keypoints_pck10_pct": got["pck10_pct"],
               "keypoints_median_px": got["median_px"],
               "keypoints_pck10_confident_pct": lifted["pck10_pct"],
               "keypoints_visible_count": got["count"],
               "keypoints_frames_count": float(len(images)),
               "keypoints_inference_ms": 1e3 * float(np.median(times)),
               "keypoints_inference_p95_ms": 1e3 * float(np.percentile(times, 95))}
    metrics.update(wrong_keypoints(pred, conf, uv, vis, det.edge_margin_px))
    noise = np.random.default_rng(seed).normal(0.0, 1.5, uv.shape)
    base = pck(uv + noise, uv, vis)
    baseline = {"stand_in_keypoints_pck5_pct": base["pck5_pct"],
                "stand_in_keypoints_pck10_pct": base["pck10_pct"],
                "stand_in_keypoints_median_px": base["median_px"]}
    return metrics, baseline


def _pipeline(quick: bool, seed: int) -> dict[str, float]:
    from pps_bt.experiments.bench_perception import _source_metrics, evaluate_scenes

    out = evaluate_scenes(quick, seed, trials=1, depths=("renderer", "rgbd"),
                          detector="learned")
    metrics: dict[str, float] = {}
    for name, got in out["sources"].items():
        m = _source_metrics(name, got["accuracy"], got["timings"])
        for key, value in m.items():
            if not key.endswith(("_depth_map_ms", "visible_parts_count")):
                metrics[f"pipeline_{key}"] = value
    people = out["sources"]["renderer"]["timings"].get("people", [])
    metrics["pipeline_keypoints_and_lifting_ms"] = 1e3 * float(np.mean(people)) if people else 0.0
    metrics["pipeline_frames_count"] = float(out["frames"])
    return metrics


def _objects(quick: bool, seed: int) -> dict[str, float]:
    from pps_bt.perception.learned.recogniser import LearnedRecogniser

    crops, labels, classes = object_test_set(300 if quick else 1000, _OBJ_TEST_SEED + seed)
    rec = LearnedRecogniser()
    truth = [classes[k] for k in labels]
    pred = [p for p, _ in rec.classify(crops)]
    metrics = {"objects_top1_pct": 100.0 * float(np.mean([p == t for p, t in
                                                          zip(pred, truth, strict=True)])),
               "objects_test_crops_count": float(len(crops))}
    for name in classes:
        m = np.array(truth) == name
        metrics[f"objects_{name}_top1_pct"] = 100.0 * float(np.mean(np.array(pred)[m] == name))
    new = str(rec.embedding.meta.get("holdout", "box"))
    rec.forget(new)
    teach_crops, teach_labels, _ = object_test_set(40, _TEACH_SEED + seed)
    five = teach_crops[teach_labels == classes.index(new)][:5]
    rec.teach(new, five)
    pred = [p for p, _ in rec.classify(crops)]
    m = np.array(truth) == new
    metrics["objects_taught_from_5_top1_pct"] = 100.0 * float(np.mean(np.array(pred)[m] == new))
    metrics["objects_taught_from_5_crops_count"] = float(len(five))
    metrics["objects_after_teaching_top1_pct"] = 100.0 * float(
        np.mean([p == t for p, t in zip(pred, truth, strict=True)]))
    t0 = time.perf_counter()
    rec.classify(crops[:1])
    metrics["objects_recognise_ms"] = 1e3 * (time.perf_counter() - t0)
    return metrics


def measure_learned(quick: bool = True, seed: int = 0) -> dict[str, Any]:
    """All of the module docstring's figures: ``{"metrics", "baseline", "config"}``."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    metrics, baseline = _keypoints(quick, seed)
    metrics.update(_pipeline(quick, seed))
    metrics.update(_objects(quick, seed))
    return {"metrics": metrics, "baseline": baseline,
            "config": {"keypoint_test_seed": _KP_TEST_SEED + seed,
                       "object_test_seed": _OBJ_TEST_SEED + seed,
                       "goals": {"keypoints_pck10_pct": ">= 95",
                                 "pipeline_renderer_keypoint_median_m": "<= 0.04",
                                 "keypoints_inference_ms": "<= 15",
                                 "objects_top1_pct": ">= 97",
                                 "objects_taught_from_5_top1_pct": ">= 90",
                                 "pipeline_renderer_end_to_end_fps": ">= 30"}}}
