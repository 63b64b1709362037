"""``pps-bt dataset keypoints|objects`` and ``pps-bt train keypoints|objects``.

``dataset`` renders a dataset from the simulator (:mod:`pps_bt.experiments.keypoint_dataset`);
``train`` runs the fixed, seeded recipes and writes the weight file, a ``.json`` of its
training metrics beside it (with the command that reproduces it), and for keypoints the
``.onnx`` export.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["register", "train_keypoints_command", "train_objects_command"]


def register(subparsers: Any) -> None:
    """Add ``dataset`` and ``train`` to the ``pps-bt`` parser."""
    ds = subparsers.add_parser("dataset", help="render a learned-perception dataset from the sim")
    ds.add_argument("kind", choices=("keypoints", "objects"))
    ds.add_argument("--out", required=True, help="dataset folder (manifest.json + shards)")
    ds.add_argument("--n", type=int, required=True, help="frames (keypoints) or crops (objects)")
    ds.add_argument("--seed", type=int, default=0)
    ds.add_argument("--quiet", action="store_true", help="no progress bar")
    ds.set_defaults(func=_dataset)
    tr = subparsers.add_parser("train", help="train a learned-perception model (CPU)")
    tr.add_argument("kind", choices=("keypoints", "objects"))
    tr.add_argument("--data", required=True, help="dataset folder (`pps-bt dataset ...`)")
    tr.add_argument("--out", required=True, help="weight file to write (.pt)")
    tr.add_argument("--epochs", type=int, default=None, help="default: the recipe's")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--threads", type=int, default=1)
    tr.add_argument("--limit", type=int, default=None, help="use only the first N frames")
    tr.add_argument("--init", default=None,
                    help="keypoints: fine-tune these weights instead of a fresh network")
    tr.add_argument("--pad", type=int, default=None,
                    help="keypoints: input padding [half-resolution px] (default: the recipe's)")
    tr.add_argument("--lr", type=float, default=None, help="peak learning rate (default: the "
                                                           "recipe's)")
    tr.set_defaults(func=_train)


def _dataset(args: argparse.Namespace) -> int:
    from pps_bt.experiments.keypoint_dataset import register_dataset

    return register_dataset(args)


def _command() -> str:
    return "pps-bt " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def train_keypoints_command(data: str | Path, out: str | Path, epochs: int | None = None,
                            seed: int = 0, threads: int = 2, limit: int | None = None,
                            command: str | None = None, verbose: bool = True,
                            config: Any = None, init: str | Path | None = None,
                            pad: int | None = None, lr: float | None = None
                            ) -> dict[str, Any]:
    """Train the keypoint network on a dataset folder; writes ``out`` (.pt), its
    ``.json`` metrics and ``.onnx`` export. Returns the metrics. ``config``: a
    :class:`~pps_bt.perception.learned.keypoint_net.TrainConfig` in place of the recipe's
    (with ``epochs``, ``seed`` and ``threads``); ``init``: weights to fine-tune (their
    own metrics are kept under ``init_weights``); ``pad``, ``lr``: the recipe's
    otherwise."""
    from pps_bt.perception.learned.dataset import load_keypoints
    from pps_bt.perception.learned.detector import ModelSpec, export_onnx
    from pps_bt.perception.learned.keypoint_net import TrainConfig, save_weights, train_keypoints

    t0 = time.time()
    data_set = load_keypoints(data, limit)
    if config is not None:
        cfg = config
    else:
        given: dict[str, Any] = {"epochs": epochs, "pad": pad, "lr": lr,
                                 "init": str(init) if init is not None else None}
        cfg = TrainConfig(seed=seed, threads=threads,
                          **{k: v for k, v in given.items() if v is not None})
    net, metrics = train_keypoints(data_set.images, data_set.uv, data_set.vis, data_set.world,
                                   cfg, log=(lambda s: print(s, flush=True)) if verbose else None)
    m = data_set.manifest
    meta = {
        **metrics, "keypoint_names": m["keypoint_names"], "recipe": cfg.as_dict(),
        "dataset": {"seed": m["seed"], "count": m["count"], "version": m["version"],
                    "command": m["command"]},
        "command": command or f"pps-bt train keypoints --data DIR --out {out} --seed {seed}",
        "total_wall_s": round(time.time() - t0, 1), "load_average": list(os.getloadavg()),
    }
    if cfg.init is not None:
        from pps_bt.perception.learned.keypoint_net import load_weights

        base = load_weights(cfg.init)[1]
        meta["init_weights"] = {k: base.get(k) for k in (
            "command", "recipe", "dataset", "val_pck10_pct", "val_pck5_pct", "val_median_px",
            "wall_s", "cpu_s", "init_weights") if k in base}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_weights(out, net, meta)
    export_onnx(net, out.with_suffix(".onnx"),
                ModelSpec(calibration=float(metrics["confidence_calibration"]),
                          edge_margin_px=float(metrics["edge_margin_px"])))
    out.with_suffix(".json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return meta


def train_objects_command(data: str | Path, out: str | Path, epochs: int | None = None,
                          seed: int = 0, threads: int = 2, command: str | None = None,
                          verbose: bool = True, lr: float | None = None) -> dict[str, Any]:
    """Train the object embedding and the recogniser's starting classes; writes ``out``
    (.pt) and its ``.json`` metrics. Returns the metrics. ``epochs``, ``lr``: the
    recipe's when None."""
    from pps_bt.perception.learned.dataset import load_objects
    from pps_bt.perception.learned.recogniser import ObjectTrainConfig, train_objects

    t0 = time.time()
    data_set = load_objects(data)
    given: dict[str, Any] = {k: v for k, v in (("epochs", epochs), ("lr", lr)) if v is not None}
    cfg = ObjectTrainConfig(seed=seed, threads=threads, **given)
    metrics = train_objects(data_set, out, cfg,
                            log=(lambda s: print(s, flush=True)) if verbose else None,
                            extra={"command": command or f"pps-bt train objects --data DIR "
                                                         f"--out {out} --seed {seed}",
                                   "dataset": {"seed": data_set.manifest["seed"],
                                               "count": data_set.manifest["count"],
                                               "command": data_set.manifest["command"]}})
    metrics["total_wall_s"] = round(time.time() - t0, 1)
    metrics["load_average"] = list(os.getloadavg())
    Path(out).with_suffix(".json").write_text(json.dumps(metrics, indent=1, sort_keys=True)
                                              + "\n")
    return metrics


def _train(args: argparse.Namespace) -> int:
    if args.kind == "keypoints":
        meta = train_keypoints_command(args.data, args.out, args.epochs, args.seed,
                                       args.threads, args.limit, _command(), init=args.init,
                                       pad=args.pad, lr=args.lr)
        keys: tuple[str, ...] = ("val_pck5_pct", "val_pck10_pct", "val_median_px",
                                 "edge_margin_px", "wall_s")
    else:
        meta = train_objects_command(args.data, args.out, args.epochs, args.seed,
                                     args.threads, _command(), lr=args.lr)
        keys = ("val_top1_pct", "wall_s")
    print(json.dumps({k: meta.get(k) for k in keys}))
    return 0
