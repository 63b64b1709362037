"""The keypoint network: a compact heatmap CNN, its weight files and its training recipe.

:class:`KeypointNet` takes the eye image halved to 160 x 120 (``cv2.INTER_AREA``),
padded by ``pad`` px of the mean colour on every side (8 for the shipped weights), and
gives one heatmap per keypoint (:data:`~pps_bt.perception.keypoints.KEYPOINT_NAMES`) over
the padded image at a stride of 4 in the 320 x 240 image (88 x 68 cells; 80 x 60
unpadded). Encoder: three stride-2 stages (12, 24, 48 channels; the last with dilated
convolutions, so a wrist's map sees the whole body: left and right come from context);
decoder: two feature-pyramid steps back to stride 4. About 0.1 M parameters and 90 M
multiply-adds per frame.

Why the padding: a joint a pixel beyond the image's edge looks like one a pixel inside
(the hand is in view, the wrist is not). Without room for it, the map of an unpadded
network peaks inside the image and the joint is reported there: a part that is not in
view. The padded network is trained with targets for the joints out of view (up to
16 px beyond the edge), so their peaks land in the padding and are not reported.

Decoding (:func:`decode_heatmaps`): the peak of each map, refined to a fraction of a cell
by a parabola through the log of the peak and its two neighbours on each axis (exact for
the Gaussian targets it was trained on), back to image pixels with
``u = 4 (x + 0.5) - 0.5 - 2 pad``; the confidence is the peak's value, scaled by the
weight file's calibration (visible keypoints of the validation frames at a median of
0.9, so the lifting's 0.7 threshold keeps them and drops the weak ones). The weight file
also carries an ``edge_margin_px`` (:func:`edge_margin`, calibrated on the same frames):
a keypoint decoded closer than that to the image's edge is not reported.

Weight files (:func:`save_weights`, :func:`load_weights`) are ``torch.save`` dicts
(``format``, ``version``, ``arch``, ``state_dict``, ``meta``), read with
``weights_only=True`` (no code runs on load); a damaged file, another format or an
architecture that does not match raise :class:`~pps_bt.perception.learned.errors.WeightsError`.

Training (:func:`train_keypoints`): the fixed, seeded recipe behind the shipped weights
(``pps-bt train keypoints --data DIR --out FILE``): Adam, cosine learning rate, a
foreground-weighted squared error on Gaussian target maps (sigma one cell), and
augmentation per batch (scale, shift, mirror with left and right swapped, brightness,
contrast, colour gains, noise). The shipped weights are that recipe (unpadded, 24
epochs) fine-tuned padded (``--init FILE --pad 8 --epochs 6 --lr 1e-3``).
"""

from __future__ import annotations

import io
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from pps_bt.errors import ConfigurationError
from pps_bt.perception.keypoints import KEYPOINT_NAMES
from pps_bt.perception.learned.errors import WeightsError

__all__ = ["INPUT_SIZE", "STRIDE", "KeypointNet", "TrainConfig", "decode_heatmaps",
           "load_weights", "pck", "preprocess", "save_weights", "train_keypoints",
           "FLIP_PAIRS", "WEIGHTS_FORMAT"]

INPUT_SIZE = (160, 120)
"""Network input (width, height) [px]: the 320 x 240 eye image halved."""
STRIDE = 4
"""Heatmap cell size in the full-resolution image [px]."""
WEIGHTS_FORMAT = "pps-bt-keypoint-net"
_VERSION = 1
_MEAN = np.array([0.45, 0.42, 0.40], np.float32)
_STD = np.array([0.25, 0.25, 0.25], np.float32)

FLIP_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (KEYPOINT_NAMES.index(n), KEYPOINT_NAMES.index(n.replace("left", "right")))
    for n in KEYPOINT_NAMES if n.startswith("left_"))
"""Keypoint index pairs swapped by a mirror image."""


def _conv(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class KeypointNet(nn.Module):
    """The heatmap CNN (see the module docstring).

    Args:
        keypoints: heatmaps out (one per keypoint).
        widths: channels of the three encoder stages.
        pad: border of zeros (the normalised mean colour) added on every side of the
            input [input px]: the maps then reach ``pad`` px beyond the image, where a
            joint just out of view has its peak (so that it is not reported at the edge).
    """

    def __init__(self, keypoints: int = len(KEYPOINT_NAMES),
                 widths: Sequence[int] = (12, 24, 48), pad: int = 0) -> None:
        super().__init__()
        a, b, c = (int(w) for w in widths)
        if pad < 0 or pad % 4:
            raise ConfigurationError(f"pad = {pad} must be a non-negative multiple of 4 "
                                     f"input px (the encoder's stride 8 over both borders)")
        self.pad = int(pad)
        self.arch: dict[str, Any] = {"keypoints": int(keypoints), "widths": [a, b, c],
                                     "pad": self.pad}
        self.s1 = _conv(3, a, 2)                                     # 80 x 60
        self.s2 = nn.Sequential(_conv(a, b, 2), _conv(b, b))         # 40 x 30
        self.s3 = nn.Sequential(_conv(b, c, 2), _conv(c, c), _conv(c, c, dilation=2),
                                _conv(c, c, dilation=4))             # 20 x 15
        self.lat3 = nn.Conv2d(c, b, 1)
        self.f2 = _conv(b, b)
        self.lat2 = nn.Conv2d(b, a, 1)
        self.f1 = _conv(a, a)
        self.head = nn.Conv2d(a, int(keypoints), 1)
        assert self.head.bias is not None
        nn.init.constant_(self.head.bias, -4.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, h, w) normalised images -> (B, K, (h + 2 pad) / 2, (w + 2 pad) / 2)
        heatmap logits (60 x 80 for the 120 x 160 input without padding)."""
        if self.pad:
            x = nn.functional.pad(x, (self.pad,) * 4)
        x1 = self.s1(x)
        x2 = self.s2(x1)
        x3 = self.s3(x2)
        up = nn.functional.interpolate(self.lat3(x3), size=x2.shape[-2:], mode="nearest")
        y2 = self.f2(x2 + up)
        up = nn.functional.interpolate(self.lat2(y2), size=x1.shape[-2:], mode="nearest")
        y1 = self.f1(x1 + up)
        out: torch.Tensor = self.head(y1)
        return out


def preprocess(images: np.ndarray) -> np.ndarray:
    """(H, W, 3) or (B, H, W, 3) uint8 RGB at 320 x 240 (or already 160 x 120) ->
    (B, 3, 120, 160) float32 normalised network input."""
    batch = images[None] if images.ndim == 3 else images
    w, h = INPUT_SIZE
    small = np.stack([im if im.shape[:2] == (h, w) else
                      cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) for im in batch])
    return normalise(small)


def normalise(small: np.ndarray) -> np.ndarray:
    """(B, h, w, 3) uint8 RGB -> (B, 3, h, w) float32 network input (no resizing)."""
    x = (small.astype(np.float32) * (1.0 / 255.0) - _MEAN) / _STD
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


def decode_heatmaps(heat: np.ndarray, calibration: float = 1.0, logits: bool = False,
                    pad: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(B, K, h, w) heatmaps -> ``uv`` (B, K, 2) [px, full resolution] and ``confidence``
    (B, K) in [0, 1] (see the module docstring).

    Args:
        heat: the maps, in [0, 1] (after the sigmoid) or, with ``logits``, before it
            (the sigmoid is then taken at the peaks and their neighbours only).
        calibration: confidences are multiplied by this (clipped to 1).
        logits: ``heat`` holds logits.
        pad: the network's input padding [half-resolution px] (:class:`KeypointNet`):
            the maps start ``2 pad`` full-resolution px before the image, and a peak
            there gives a ``uv`` outside the image.
    """
    b, k, h, w = heat.shape
    flat = heat.reshape(b, k, -1)
    idx = flat.argmax(axis=2)
    y, x = np.divmod(idx, w)
    bi, ki = np.meshgrid(np.arange(b), np.arange(k), indexing="ij")
    xm, xp = np.clip(x - 1, 0, w - 1), np.clip(x + 1, 0, w - 1)
    ym, yp = np.clip(y - 1, 0, h - 1), np.clip(y + 1, 0, h - 1)
    # the peak and its four neighbours: (5, B, K)
    vals = np.stack([heat[bi, ki, y, x], heat[bi, ki, y, xm], heat[bi, ki, y, xp],
                     heat[bi, ki, ym, x], heat[bi, ki, yp, x]]).astype(np.float64)
    if logits:
        logp = -np.logaddexp(0.0, -vals)            # log sigmoid
        peak = np.exp(logp[0])
    else:
        logp = np.log(np.clip(vals, 1e-6, 1.0))
        peak = vals[0]

    def offset(lm: np.ndarray, l0: np.ndarray, lp: np.ndarray) -> np.ndarray:
        den = lm - 2.0 * l0 + lp
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.where(den < -1e-6, 0.5 * (lm - lp) / den, 0.0)
        return np.clip(off, -0.5, 0.5)

    dx = offset(logp[1], logp[0], logp[2])
    dy = offset(logp[3], logp[0], logp[4])
    dx = np.where((x > 0) & (x < w - 1), dx, 0.0)
    dy = np.where((y > 0) & (y < h - 1), dy, 0.0)
    uv = np.stack([STRIDE * (x + dx + 0.5) - 0.5, STRIDE * (y + dy + 0.5) - 0.5],
                  axis=-1) - 2.0 * pad
    return uv, np.clip(peak * calibration, 0.0, 1.0)


def save_weights(path: str | Path, net: KeypointNet, meta: dict[str, Any]) -> None:
    """Write a weight file (see the module docstring); ``meta`` must be JSON data."""
    state = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    torch.save({"format": WEIGHTS_FORMAT, "version": _VERSION, "arch": json.dumps(net.arch),
                "state_dict": state, "meta": json.dumps(meta)}, str(path))


def load_weights(path: str | Path) -> tuple[KeypointNet, dict[str, Any]]:
    """A :class:`KeypointNet` in eval mode and its ``meta`` from a weight file.

    Raises:
        WeightsError: no such file, not a torch file (damaged, truncated), another
            format or version, or weights that do not fit the architecture they name.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise WeightsError(f"keypoint weights {p} cannot be read ({exc})") from None
    try:
        blob = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for a bad file
        raise WeightsError(
            f"{p} is not a keypoint weight file (damaged or not written by torch.save: "
            f"{type(exc).__name__}); retrain with `pps-bt train keypoints` or reinstall "
            f"the package's weights") from None
    if not isinstance(blob, dict) or blob.get("format") != WEIGHTS_FORMAT:
        raise WeightsError(f"{p} is not a {WEIGHTS_FORMAT} file (format "
                           f"{blob.get('format') if isinstance(blob, dict) else type(blob)})")
    if blob.get("version") != _VERSION:
        raise WeightsError(f"{p} is weight format version {blob.get('version')}; this code "
                           f"reads version {_VERSION}: retrain with `pps-bt train keypoints`")
    try:
        arch = json.loads(blob["arch"])
        net = KeypointNet(arch["keypoints"], arch["widths"], int(arch.get("pad", 0)))
        net.load_state_dict(blob["state_dict"], strict=True)
        meta: dict[str, Any] = json.loads(blob["meta"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise WeightsError(f"{p}: weights do not match the network they name "
                           f"({str(exc).splitlines()[0][:200]})") from None
    if arch["keypoints"] != len(meta.get("keypoint_names", KEYPOINT_NAMES)):
        raise WeightsError(f"{p}: {arch['keypoints']} heatmaps but "
                           f"{len(meta.get('keypoint_names', []))} keypoint names")
    net.eval()
    return net, meta


# ---------------------------------------------------------------------------- training
class TrainConfig:
    """The recipe's settings (the defaults made the shipped weights).

    Attributes:
        epochs: passes over the training frames.
        batch: frames per step.
        lr: peak learning rate (Adam, cosine decay to 5 %).
        seed: seed of the initialisation, the batches and the augmentation.
        threads: torch CPU threads.
        val_fraction: the last worlds' frames held out for validation (not trained on).
        sigma_cells: target Gaussian's standard deviation [heatmap cells].
        foreground_weight: extra weight of the target's pixels in the squared error.
        crop: (w, h) of the training crops of the half-resolution images [px].
        widths: the network's encoder channels.
        pad: the network's input padding [half-resolution px] (:class:`KeypointNet`).
        init: a weight file to start from (fine-tuning; its widths are kept, ``pad``
            replaces its padding); None: a fresh network.
    """

    def __init__(self, epochs: int = 24, batch: int = 16, lr: float = 3e-3, seed: int = 0,
                 threads: int = 1, val_fraction: float = 0.08, sigma_cells: float = 1.0,
                 foreground_weight: float = 30.0, crop: tuple[int, int] = (112, 88),
                 widths: tuple[int, int, int] = (12, 24, 48), pad: int = 0,
                 init: str | None = None) -> None:
        self.pad, self.init = int(pad), (str(init) if init is not None else None)
        self.crop = (int(crop[0]), int(crop[1]))
        self.widths = tuple(int(w) for w in widths)
        self.epochs, self.batch, self.lr, self.seed = int(epochs), int(batch), float(lr), int(seed)
        self.threads, self.val_fraction = int(threads), float(val_fraction)
        self.sigma_cells, self.foreground_weight = float(sigma_cells), float(foreground_weight)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in vars(self).items()}


def _targets(uv: np.ndarray, known: np.ndarray, sigma: float,
             size: tuple[int, int] = INPUT_SIZE, pad: int = 0) -> np.ndarray:
    """(B, K, 2) [px] + (B, K) which keypoints have a target (bool, or visibility > 0)
    -> (B, K, (h + 2 pad)/2, (w + 2 pad)/2) Gaussian target maps for network inputs of
    ``size`` (w, h) [half-resolution px] padded by ``pad``."""
    w, h = (size[0] + 2 * pad) // 2, (size[1] + 2 * pad) // 2
    cx = (uv[..., 0] + 0.5) / STRIDE - 0.5 + pad / 2.0
    cy = (uv[..., 1] + 0.5) / STRIDE - 0.5 + pad / 2.0
    xs = np.arange(w, dtype=np.float32)
    ys = np.arange(h, dtype=np.float32)
    gx = np.exp(-0.5 * ((xs[None, None] - cx[..., None]) / sigma) ** 2)
    gy = np.exp(-0.5 * ((ys[None, None] - cy[..., None]) / sigma) ** 2)
    t = gy[..., :, None] * gx[..., None, :]
    inside = (cx > -0.5) & (cx < w - 0.5) & (cy > -0.5) & (cy < h - 0.5) & (known > 0)
    return (t * inside[..., None, None]).astype(np.float32)


def _augment(images: np.ndarray, uv: np.ndarray, vis: np.ndarray,
             rng: np.random.Generator, size: tuple[int, int] = INPUT_SIZE
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame random affine (scale 0.8-1.25, shift 10 %, mirror) of 160 x 120 images
    into ``size`` (w, h) [px] crops (a fully convolutional net trains on crops: less
    work per frame), labels moved with them (full-resolution px of the crop), then
    photometric changes."""
    w, h = INPUT_SIZE
    ow, oh = size
    out = np.empty((len(images), oh, ow, 3), np.uint8)
    uv2, vis2 = uv.copy(), vis.copy()
    for i in range(len(images)):
        s = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
        tx, ty = rng.uniform(-0.1, 0.1) * w, rng.uniform(-0.1, 0.1) * h
        flip = rng.random() < 0.5
        a = np.array([[s * (-1.0 if flip else 1.0), 0.0, 0.0], [0.0, s, 0.0]])
        # about the image centre, in half-resolution pixel centres
        c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        c_out = np.array([(ow - 1) / 2.0, (oh - 1) / 2.0])
        c_out += rng.uniform(-0.5, 0.5, 2) * np.array([w - ow, h - oh])
        a[:, 2] = c_out + np.array([tx, ty]) - a[:, :2] @ c
        fill = tuple(float(v) for v in rng.uniform(0, 255, 3))
        out[i] = cv2.warpAffine(images[i], a, (ow, oh), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=fill)
        half = (uv[i] + 0.5) / 2.0 - 0.5                    # full -> half resolution px
        moved = half @ a[:, :2].T + a[:, 2]
        uv2[i] = (moved + 0.5) * 2.0 - 0.5
        if flip:
            for l_i, r_i in FLIP_PAIRS:
                uv2[i, [l_i, r_i]] = uv2[i, [r_i, l_i]]
                vis2[i, [l_i, r_i]] = vis2[i, [r_i, l_i]]
    f = out.astype(np.float32)
    gain = rng.uniform(0.6, 1.4, (len(f), 1, 1, 1)) * rng.uniform(0.85, 1.15, (len(f), 1, 1, 3))
    mean = f.mean(axis=(1, 2, 3), keepdims=True)
    contrast = rng.uniform(0.7, 1.3, (len(f), 1, 1, 1))
    f = (f - mean) * contrast + mean
    f = f * gain + rng.normal(0.0, 1.0, f.shape).astype(np.float32) * rng.uniform(
        0.0, 8.0, (len(f), 1, 1, 1))
    return np.clip(f, 0, 255).astype(np.uint8), uv2, vis2


def pck(pred: np.ndarray, uv: np.ndarray, vis: np.ndarray, conf: np.ndarray | None = None,
        min_conf: float = 0.0) -> dict[str, float]:
    """PCK at 5 and 10 px and the median error [px] over the visible keypoints
    (``vis == 2``); a keypoint reported under ``min_conf`` counts as a miss."""
    m = vis == 2
    err = np.linalg.norm(pred - uv, axis=-1)[m]
    if conf is not None:
        err = np.where(conf[m] >= min_conf, err, np.inf)
    if err.size == 0:
        return {"pck5_pct": 0.0, "pck10_pct": 0.0, "median_px": float("nan"), "count": 0.0}
    return {"pck5_pct": 100.0 * float((err <= 5.0).mean()),
            "pck10_pct": 100.0 * float((err <= 10.0).mean()),
            "median_px": float(np.median(err)), "count": float(err.size)}


def predict(net: KeypointNet, small: np.ndarray, calibration: float = 1.0,
            batch: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints of (N, 120, 160, 3) uint8 half-resolution images: ``uv`` (N, K, 2)
    [full-resolution px] and ``confidence`` (N, K)."""
    net.eval()
    uvs, confs = [], []
    with torch.no_grad():
        for i in range(0, len(small), batch):
            heat = torch.sigmoid(net(torch.from_numpy(preprocess(small[i:i + batch])))).numpy()
            u, c = decode_heatmaps(heat, calibration, pad=net.pad)
            uvs.append(u)
            confs.append(c)
    return np.concatenate(uvs), np.concatenate(confs)


def train_keypoints(images: np.ndarray, uv: np.ndarray, vis: np.ndarray, world: np.ndarray,
                    config: TrainConfig | None = None,
                    log: Callable[[str], None] | None = None
                    ) -> tuple[KeypointNet, dict[str, Any]]:
    """Train a :class:`KeypointNet` (the recipe of the module docstring).

    Args:
        images: (N, 240, 320, 3) or (N, 120, 160, 3) uint8 RGB.
        uv, vis, world: the dataset's labels
            (:class:`~pps_bt.perception.learned.dataset.KeypointData`).
        config: the recipe's settings.
        log: where progress lines go (None: nowhere).

    Returns:
        The network (eval mode) and its training metrics: ``loss_per_epoch`` (augmented
        batches), ``probe_loss_before`` / ``_after`` (32 training frames as they are,
        before and after training), validation
        PCK and median error, the confidence calibration, wall time.
    """
    cfg = config or TrainConfig()
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(max(cfg.threads, 1))
    rng = np.random.default_rng(cfg.seed)
    t0 = time.time()
    c0 = time.process_time()
    small = preprocess_uint8(images)
    worlds = np.unique(world)
    n_val_worlds = max(1, int(round(cfg.val_fraction * len(worlds)))) if len(worlds) > 1 else 0
    val_mask = np.isin(world, worlds[len(worlds) - n_val_worlds:]) if n_val_worlds else (
        np.zeros(len(world), bool))
    train_idx = np.flatnonzero(~val_mask)
    val_idx = np.flatnonzero(val_mask)
    if cfg.init is not None:
        start, _ = load_weights(cfg.init)
        net = KeypointNet(start.arch["keypoints"], start.arch["widths"], cfg.pad)
        net.load_state_dict(start.state_dict())
    else:
        net = KeypointNet(widths=cfg.widths, pad=cfg.pad)
    known = target_mask(uv, vis, cfg.pad)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=1e-5)
    steps_per_epoch = max(1, len(train_idx) // cfg.batch)
    total = cfg.epochs * steps_per_epoch
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(s / total, 1.0))))
    probe = train_idx[:32]

    def probe_loss() -> float:
        """The loss on up to 32 training frames as they are (no augmentation)."""
        net.eval()
        with torch.no_grad():
            target = torch.from_numpy(_targets(uv[probe], known[probe], cfg.sigma_cells,
                                               INPUT_SIZE, cfg.pad))
            pred = torch.sigmoid(net(torch.from_numpy(normalise(small[probe]))))
            weight = 1.0 + cfg.foreground_weight * target
            return float((weight * (pred - target) ** 2).mean())

    loss_before = probe_loss()
    losses: list[float] = []
    for epoch in range(cfg.epochs):
        net.train()
        order = rng.permutation(train_idx)
        running = []
        for s in range(steps_per_epoch):
            b = order[s * cfg.batch:(s + 1) * cfg.batch]
            ims, u, k = _augment(small[b], uv[b], known[b], rng, cfg.crop)
            target = torch.from_numpy(_targets(u, k, cfg.sigma_cells, cfg.crop, cfg.pad))
            x = torch.from_numpy(normalise(ims))
            pred = torch.sigmoid(net(x))
            weight = 1.0 + cfg.foreground_weight * target
            loss = (weight * (pred - target) ** 2).mean()
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            sched.step()
            running.append(float(loss.detach()))
        losses.append(float(np.mean(running)))
        if log is not None:
            log(f"epoch {epoch + 1}/{cfg.epochs} loss {losses[-1]:.5f} "
                f"({time.time() - t0:.0f} s)")
    net.eval()
    metrics: dict[str, Any] = {"loss_per_epoch": [round(v, 6) for v in losses],
                               "probe_loss_before": loss_before,
                               "probe_loss_after": probe_loss(),
                               "train_frames": int(len(train_idx)),
                               "val_frames": int(len(val_idx))}
    calib_idx = val_idx if len(val_idx) else train_idx[:200]
    val_uv, conf = predict(net, small[calib_idx])
    peaks = conf[vis[calib_idx] == 2]
    calibration = float(0.9 / max(np.median(peaks), 1e-3)) if peaks.size else 1.0
    metrics["confidence_calibration"] = calibration
    metrics["edge_margin_px"] = edge_margin(val_uv, conf * calibration, uv[calib_idx])
    metrics.update({f"val_{k}": v for k, v in
                    pck(val_uv, uv[calib_idx], vis[calib_idx]).items()})
    metrics["wall_s"] = round(time.time() - t0, 1)
    metrics["cpu_s"] = round(time.process_time() - c0, 1)
    metrics["threads"] = cfg.threads
    return net, metrics


def target_mask(uv: np.ndarray, vis: np.ndarray, pad: int,
                image_size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """(N, K) int8: which keypoints get a target map: the seen ones (``vis > 0``) and,
    for a padded network, those out of the image too (their peak belongs in the
    padding; a joint hidden behind something in the image gets none). ``uv`` (N, K, 2)
    [px]; (-1, -1) marks a keypoint behind the camera."""
    from pps_bt.perception.keypoints import within_image

    known = vis > 0
    if pad:
        behind = (uv[..., 0] == -1.0) & (uv[..., 1] == -1.0)
        known |= ~within_image(uv, image_size) & ~behind
    return known.astype(np.int8)


EDGE_MARGINS_PX = tuple(range(0, 17))
"""The margins :func:`edge_margin` chooses from [px]."""


def edge_margin(pred: np.ndarray, conf: np.ndarray, uv: np.ndarray,
                threshold: float = 0.7, max_rate: float = 0.01,
                image_size: tuple[int, int] = (320, 240)) -> float:
    """The image border [px] in which a keypoint is not reported, calibrated on
    validation frames: the smallest of :data:`EDGE_MARGINS_PX` at which at most
    ``max_rate`` of the keypoints that would be lifted (``conf >= threshold``, decoded
    ``pred`` (N, K, 2) [px] inside the image, at least the margin from its edge) are
    out of view in truth (``uv`` (N, K, 2) [px]). A network sees a hand at the border
    alike whether the wrist is a pixel inside or outside: without the margin the
    wrist just out of view is reported (a wrong part; a missed one is safer)."""
    from pps_bt.perception.keypoints import within_image

    out = ~within_image(uv, image_size)
    for m in EDGE_MARGINS_PX:
        kept = (conf >= threshold) & within_image(pred, image_size, m)
        if not kept.any() or out[kept].mean() <= max_rate:
            return float(m)
    return float(EDGE_MARGINS_PX[-1])


def preprocess_uint8(images: np.ndarray) -> np.ndarray:
    """(N, 240, 320, 3) uint8 -> (N, 120, 160, 3) uint8 (``INTER_AREA``); already half
    resolution is returned as is."""
    w, h = INPUT_SIZE
    if images.shape[1:3] == (h, w):
        return images
    return np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) for im in images])
