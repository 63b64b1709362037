"""A teachable object recogniser: CNN embeddings and a regularised least-squares classifier.

As in the thesis (§4.2.2), an object's image crop becomes a feature vector from a small
CNN, and a linear classifier on those features is solved in closed form (ridge
regression on one-hot targets), so that a class is learnt from a few labelled crops the
moment the partner names an object ("this is a mug"), renamed, or forgotten, without
retraining the network.

* :class:`EmbeddingNet`: 48 x 48 crop -> 112 features: the global averages of its three
  stages (16, 32, 64 channels; the early ones keep colour, the late ones shape),
  L2-normalised, plus a constant 1 (the classifier's bias). Trained once
  (:func:`train_objects`, ``pps-bt train objects``) as a classifier of the props but one
  (``holdout``, the box: the class the bench teaches at run time is one the network
  never saw); the training head is dropped.
* :class:`RLSMemory`: per class ``c`` the sums ``G_c = Σ φ φᵀ`` and ``s_c = Σ φ`` of its
  crops' features and their count ``n_c``. The weights are
  ``W = (Σ_c w_c G_c + λ I)⁻¹ [w_c s_c]_c`` with ``w_c = n̄ / n_c`` (every class weighs
  the same however many crops it was taught with; ``λ`` = ``ridge``); teaching adds to
  a class's sums, forgetting drops them, renaming moves them: each is exact and costs one
  (113 x 113) solve. The score of a crop for class ``c`` is ``φᵀ W_c`` (about 1 for its
  class, 0 for others); under ``min_score`` the answer is ``"unknown"``.
* :class:`LearnedRecogniser`: the :class:`~pps_bt.perception.recognition.Recogniser` the
  object stage uses. It labels an :class:`~pps_bt.perception.objects.ObjectObservation`
  from the crop of its ``box_px`` in the frame's image (the stage hands it the image
  passed to :meth:`LearnedRecogniser.recognise`).

Persistence with the OPC: a recogniser made with ``LearnedRecogniser.for_opc(opc)``
keeps its memory in the file :func:`memory_path` gives, ``<opc file>.objects.npz``,
beside the OPC's database (an in-memory OPC: nowhere); every ``teach``, ``rename`` and
``forget`` rewrites it (atomically), and a new recogniser for the same OPC file starts
from it: what the partner taught survives a restart. The starting classes (the props)
come with the shipped weights (``pps_bt/perception/weights/objects.pt``).
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from pps_bt.errors import ConfigurationError
from pps_bt.perception.learned.errors import WeightsError
from pps_bt.perception.objects import ObjectObservation
from pps_bt.perception.recognition import UNKNOWN, Recognition

__all__ = ["CROP_PX", "EMBEDDING_DIM", "EmbeddingNet", "LearnedRecogniser", "ObjectTrainConfig",
           "RLSMemory", "crop_box", "default_object_weights", "memory_path", "train_objects"]

CROP_PX = 48
"""Side of the crops the embedding takes [px]."""
EMBEDDING_DIM = 16 + 32 + 64 + 1
"""Features per crop (the three stages' averages and the bias)."""
_FORMAT = "pps-bt-object-embedding"
_MEMORY_FORMAT = "pps-bt-rls-memory"
_VERSION = 1


def default_object_weights() -> Path:
    """The shipped embedding weights and starting classes (a file in the package)."""
    return Path(str(resources.files("pps_bt.perception") / "weights" / "objects.pt"))


def crop_box(image: np.ndarray, box: tuple[float, float, float, float],
             size: int = CROP_PX, grow: float = 1.25) -> np.ndarray:
    """The square (size, size, 3) crop around ``box`` (u0, v0, u1, v1) [px], its longer
    side grown by ``grow`` (the object and a margin), the image edge repeated outside."""
    u0, v0, u1, v1 = (float(b) for b in box)
    side = max(u1 - u0, v1 - v0, 4.0) * grow
    cu, cv = (u0 + u1) / 2.0, (v0 + v1) / 2.0
    s = size / side
    a = np.array([[s, 0.0, (size - 1) / 2.0 - s * cu], [0.0, s, (size - 1) / 2.0 - s * cv]])
    out: np.ndarray = cv2.warpAffine(np.ascontiguousarray(image), a, (size, size),
                                     flags=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REPLICATE)
    return out


def _torch() -> Any:
    return torch


def _conv(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class _Net(nn.Module):
    """The embedding CNN with its training head (``fc``)."""

    def __init__(self, classes: int) -> None:
        super().__init__()
        self.c1 = _conv(3, 16, 2)
        self.c2 = _conv(16, 32, 2)
        self.c3 = nn.Sequential(_conv(32, 64, 2), _conv(64, 64, 1))
        self.fc = nn.Linear(EMBEDDING_DIM - 1, classes)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, 48, 48) -> (B, 112) L2-normalised stage averages."""
        a = self.c1(x)
        b = self.c2(a)
        c = self.c3(b)
        f = torch.cat([a.mean((2, 3)), b.mean((2, 3)), c.mean((2, 3))], dim=1)
        return nn.functional.normalize(f, dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.fc(self.features(x) * 8.0)
        return out


def _make_net(classes: int) -> _Net:
    return _Net(classes)


class EmbeddingNet:
    """The crop embedding (see the module docstring), loaded from a weight file.

    Raises:
        WeightsError: a missing, damaged or mismatched file.
    """

    def __init__(self, path: str | Path | None = None, threads: int = 1) -> None:
        p = Path(path) if path is not None else default_object_weights()
        blob = _load_blob(p, _FORMAT)
        torch = _torch()
        torch.set_num_threads(max(int(threads), 1))
        try:
            meta = json.loads(blob["meta"])
            net = _make_net(len(meta["trained_classes"]))
            net.load_state_dict(blob["state_dict"], strict=True)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise WeightsError(f"{p}: weights do not match the embedding network "
                               f"({str(exc).splitlines()[0][:200]})") from None
        net.eval()
        self.path = p
        self.meta: dict[str, Any] = meta
        self._net = net
        self.default_memory = RLSMemory.from_arrays(blob["memory"], where=str(p))

    def embed(self, crops: np.ndarray) -> np.ndarray:
        """(N, 48, 48, 3) uint8 RGB crops -> (N, :data:`EMBEDDING_DIM`) features."""
        return embed(self._net, crops)


def _normalise(crops: np.ndarray) -> np.ndarray:
    x = crops.astype(np.float32) * (1.0 / 255.0) - 0.5
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2) / 0.25)


def embed(net: Any, crops: np.ndarray) -> np.ndarray:
    """Features of crops with a torch embedding network (eval mode), bias column added."""
    torch = _torch()
    batch = crops[None] if crops.ndim == 3 else crops
    if batch.shape[1:3] != (CROP_PX, CROP_PX):
        batch = np.stack([cv2.resize(c, (CROP_PX, CROP_PX), interpolation=cv2.INTER_AREA)
                          for c in batch])
    with torch.no_grad():
        f = net.features(torch.from_numpy(_normalise(batch))).numpy().astype(np.float64)
    out: np.ndarray = np.concatenate([f, np.ones((len(f), 1))], axis=1)
    return out


def _load_blob(p: Path, fmt: str) -> dict[str, Any]:
    torch = _torch()
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise WeightsError(f"object weights {p} cannot be read ({exc}); train them with "
                           f"`pps-bt train objects --data DIR --out {p}`") from None
    try:
        blob = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for a bad file
        raise WeightsError(f"{p} is not an object weight file (damaged or not written by "
                           f"torch.save: {type(exc).__name__}); retrain with `pps-bt train "
                           f"objects` or reinstall the package's weights") from None
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise WeightsError(f"{p} is not a {fmt} file")
    if blob.get("version") != _VERSION:
        raise WeightsError(f"{p} is version {blob.get('version')}; this code reads "
                           f"{_VERSION}: retrain with `pps-bt train objects`")
    return dict(blob)


@dataclass
class _Class:
    gram: np.ndarray
    total: np.ndarray
    count: int


class RLSMemory:
    """The classes taught so far and their closed-form ridge classifier (see the module
    docstring).

    Args:
        ridge: the regulariser ``λ`` (on class-balanced sums: a class counts as one).
        min_score: best score under which a crop is ``"unknown"``.
    """

    def __init__(self, ridge: float = 0.02, min_score: float = 0.35) -> None:
        if not (np.isfinite(ridge) and ridge > 0):
            raise ConfigurationError(f"ridge {ridge} must be > 0")
        if not 0.0 <= min_score <= 1.0:
            raise ConfigurationError(f"min_score {min_score} must be in [0, 1]")
        self.ridge = float(ridge)
        self.min_score = float(min_score)
        self._classes: dict[str, _Class] = {}
        self._weights: np.ndarray | None = None

    @property
    def classes(self) -> tuple[str, ...]:
        """The class names, in the order of the score columns."""
        return tuple(self._classes)

    def count(self, name: str) -> int:
        """How many crops class ``name`` was taught with."""
        return self._get(name).count

    def _get(self, name: str) -> _Class:
        try:
            return self._classes[name]
        except KeyError:
            raise ConfigurationError(f"no class {name!r}; known: {list(self._classes)}"
                                     ) from None

    def add(self, name: str, features: np.ndarray) -> None:
        """Teach class ``name`` (new or known) the (N, d) features of N crops."""
        if not isinstance(name, str) or not name.strip() or name == UNKNOWN:
            raise ConfigurationError(f"a class needs a name other than {UNKNOWN!r}, got {name!r}")
        f = np.asarray(features, dtype=np.float64)
        if (f.ndim != 2 or f.shape[0] == 0 or f.shape[1] != EMBEDDING_DIM
                or not np.isfinite(f).all()):
            raise ConfigurationError(f"features must be a finite (N >= 1, {EMBEDDING_DIM}) "
                                     f"array, got {f.shape}")
        c = self._classes.get(name)
        if c is None:
            c = self._classes[name] = _Class(np.zeros((EMBEDDING_DIM, EMBEDDING_DIM)),
                                             np.zeros(EMBEDDING_DIM), 0)
        c.gram += f.T @ f
        c.total += f.sum(axis=0)
        c.count += len(f)
        self._weights = None

    def rename(self, old: str, new: str) -> None:
        """Call class ``old`` ``new`` (merged into ``new`` when that exists)."""
        c = self._get(old)
        if new == old:
            return
        if not isinstance(new, str) or not new.strip() or new == UNKNOWN:
            raise ConfigurationError(f"a class needs a name other than {UNKNOWN!r}, got {new!r}")
        del self._classes[old]
        if new in self._classes:
            t = self._classes[new]
            t.gram += c.gram
            t.total += c.total
            t.count += c.count
        else:
            self._classes[new] = c
        self._weights = None

    def forget(self, name: str) -> None:
        """Drop class ``name`` and everything it was taught."""
        self._get(name)
        del self._classes[name]
        self._weights = None

    def weights(self) -> np.ndarray:
        """(d, C) classifier weights (solved when the classes changed)."""
        if self._weights is None:
            if not self._classes:
                raise ConfigurationError("the recogniser knows no class yet: teach one first")
            counts = np.array([c.count for c in self._classes.values()], float)
            w = counts.mean() / counts
            gram = sum(wc * c.gram for wc, c in zip(w, self._classes.values(), strict=True))
            rhs = np.stack([wc * c.total for wc, c in zip(w, self._classes.values(),
                                                          strict=True)], axis=1)
            a = gram + self.ridge * counts.mean() * np.eye(EMBEDDING_DIM)
            self._weights = np.linalg.solve(a, rhs)
        return self._weights

    def scores(self, features: np.ndarray) -> np.ndarray:
        """(N, C) class scores of (N, d) features."""
        out: np.ndarray = np.asarray(features, np.float64) @ self.weights()
        return out

    def predict(self, features: np.ndarray) -> list[tuple[str, float]]:
        """``(label, confidence)`` per row (``"unknown"`` under ``min_score``)."""
        s = self.scores(features)
        names = self.classes
        out = []
        for row in s:
            k = int(np.argmax(row))
            best = float(row[k])
            out.append((names[k], min(best, 1.0)) if best >= self.min_score
                       else (UNKNOWN, float(np.clip(1.0 - best, 0.0, 1.0))))
        return out

    # ------------------------------------------------------------------ persistence
    def to_arrays(self) -> dict[str, np.ndarray]:
        """The memory as plain arrays (for ``np.savez`` or a torch file)."""
        names = list(self._classes)
        return {
            "format": np.array(_MEMORY_FORMAT), "version": np.array(_VERSION),
            "names": np.array(names if names else [""])[: len(names)],
            "gram": np.stack([c.gram for c in self._classes.values()]) if names
            else np.zeros((0, EMBEDDING_DIM, EMBEDDING_DIM)),
            "total": np.stack([c.total for c in self._classes.values()]) if names
            else np.zeros((0, EMBEDDING_DIM)),
            "count": np.array([c.count for c in self._classes.values()], np.int64),
            "ridge": np.array(self.ridge), "min_score": np.array(self.min_score),
        }

    @classmethod
    def from_arrays(cls, arrays: Any, where: str = "memory") -> RLSMemory:
        """The inverse of :meth:`to_arrays` (arrays or torch tensors).

        Raises:
            WeightsError: not a memory of this format, or of another feature size.
        """
        try:
            def arr(k: str) -> np.ndarray:
                v = arrays[k]
                return np.asarray(v.numpy() if hasattr(v, "numpy") else v)

            fmt = str(arr("format")) if "format" in arrays else _MEMORY_FORMAT
            if fmt != _MEMORY_FORMAT or int(arr("version")) != _VERSION:
                raise WeightsError(f"{where} is not a {_MEMORY_FORMAT} version {_VERSION} file")
            names = [str(n) for n in arr("names").tolist()]
            gram, total, count = arr("gram"), arr("total"), arr("count")
            mem = cls(float(arr("ridge")), float(arr("min_score")))
        except WeightsError:
            raise
        except (KeyError, ValueError, TypeError) as exc:
            raise WeightsError(f"{where}: recogniser memory is malformed ({exc})") from None
        if gram.shape != (len(names), EMBEDDING_DIM, EMBEDDING_DIM) or \
                total.shape != (len(names), EMBEDDING_DIM) or count.shape != (len(names),):
            raise WeightsError(f"{where}: recogniser memory is for {gram.shape[1:]} features, "
                               f"this embedding gives {EMBEDDING_DIM}")
        for i, n in enumerate(names):
            mem._classes[n] = _Class(gram[i].astype(np.float64), total[i].astype(np.float64),
                                     int(count[i]))
        return mem

    def save(self, path: str | Path) -> None:
        """Write the memory to ``path`` (npz, atomically: a crash leaves the old file)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=p.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **self.to_arrays())  # type: ignore[arg-type]
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def load(cls, path: str | Path) -> RLSMemory:
        """Read a memory written by :meth:`save`.

        Raises:
            WeightsError: a missing, damaged or mismatched file.
        """
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise WeightsError(f"recogniser memory {p} cannot be read ({exc}); delete it to "
                               f"start again from the shipped classes") from None
        return cls.from_arrays(arrays, where=str(p))


def memory_path(opc: Any) -> Path | None:
    """Where the recogniser of an OPC keeps its memory: ``<opc file>.objects.npz`` beside
    the OPC's database, or None for an OPC without a file."""
    path = getattr(opc, "path", None)
    if not path or str(path) == ":memory:":
        return None
    p = Path(str(path))
    return p.with_name(p.name + ".objects.npz")


class LearnedRecogniser:
    """Labels objects by CNN embedding and the RLS classifier (see the module docstring).

    Args:
        weights: the embedding weight file; None: the shipped one.
        memory: the file the taught classes live in: loaded when it exists (else the
            shipped starting classes), rewritten by every change; None: memory only.
        threads: CPU threads of the embedding.
    """

    def __init__(self, weights: str | Path | None = None, memory: str | Path | None = None,
                 threads: int = 1) -> None:
        self.embedding = EmbeddingNet(weights, threads)
        self.memory_file = Path(memory) if memory is not None else None
        if self.memory_file is not None and self.memory_file.exists():
            self.memory = RLSMemory.load(self.memory_file)
        else:
            self.memory = RLSMemory.from_arrays(self.embedding.default_memory.to_arrays())

    @classmethod
    def for_opc(cls, opc: Any, weights: str | Path | None = None) -> LearnedRecogniser:
        """A recogniser whose memory lives beside ``opc``'s file (:func:`memory_path`)."""
        return cls(weights, memory_path(opc))

    @property
    def classes(self) -> tuple[str, ...]:
        """What it can name."""
        return self.memory.classes

    def _changed(self) -> None:
        if self.memory_file is not None:
            self.memory.save(self.memory_file)

    def teach(self, name: str, crops: Sequence[np.ndarray] | np.ndarray) -> None:
        """Learn (more of) class ``name`` from (H, W, 3) uint8 RGB crops ("this is a mug")."""
        batch = np.stack(list(crops)) if not isinstance(crops, np.ndarray) else crops
        if batch.ndim == 3:
            batch = batch[None]
        if batch.ndim != 4 or batch.shape[-1] != 3 or batch.dtype != np.uint8 or not len(batch):
            raise ConfigurationError(f"teach needs (H, W, 3) uint8 RGB crops, got {batch.shape} "
                                     f"{batch.dtype}")
        self.memory.add(name, self.embedding.embed(batch))
        self._changed()

    def teach_observation(self, name: str, image: np.ndarray,
                          observation: ObjectObservation) -> None:
        """Learn class ``name`` from an observed object's crop of ``image``."""
        self.teach(name, [crop_box(image, observation.box_px)])

    def rename(self, old: str, new: str) -> None:
        """Call class ``old`` ``new`` from now on."""
        self.memory.rename(old, new)
        self._changed()

    def forget(self, name: str) -> None:
        """Forget class ``name``."""
        self.memory.forget(name)
        self._changed()

    def classify(self, crops: np.ndarray) -> list[tuple[str, float]]:
        """``(label, confidence)`` of each (N, H, W, 3) uint8 crop."""
        return self.memory.predict(self.embedding.embed(crops))

    def recognise(self, observation: ObjectObservation,
                  image: np.ndarray | None = None) -> Recognition:
        """The label of an observation from its crop (``box_px``) of ``image``.

        Raises:
            ConfigurationError: no image given (the object stage passes its frame's).
        """
        if not isinstance(observation, ObjectObservation):
            raise ConfigurationError(
                f"recognise needs an ObjectObservation, got {type(observation).__name__}")
        if image is None:
            raise ConfigurationError("LearnedRecogniser needs the frame's image: "
                                     "recognise(observation, image)")
        f = self.embedding.embed(crop_box(np.asarray(image), observation.box_px)[None])
        scores = self.memory.scores(f)[0]
        (label, conf), = self.memory.predict(f)
        return Recognition(label, conf, {n: float(s) for n, s in zip(self.classes, scores,
                                                                     strict=True)})


# ---------------------------------------------------------------------------- training
@dataclass(frozen=True)
class ObjectTrainConfig:
    """The embedding's recipe.

    Attributes:
        epochs: passes over the crops; batch: crops per step; lr: Adam's rate (cosine).
        seed: of the initialisation, batches and augmentation; threads: torch threads.
        holdout: a class left out of the network's training (taught to the memory from
            its crops like any other; the bench teaches it from 5).
        val_fraction: crops held out for the validation figures.
    """

    epochs: int = 30
    batch: int = 64
    lr: float = 3e-3
    seed: int = 0
    threads: int = 1
    holdout: str = "box"
    val_fraction: float = 0.15


def _augment_crops(crops: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Mirror, zoom (0.7-1.4 about a jittered centre: another box size), blur (a prop
    farther away), a random patch of another colour (a finger, a neighbour in front),
    brightness, colour gains, noise and a shift of up to 4 px."""
    out = crops.copy()
    n = out.shape[1]
    for i in range(len(out)):
        z = float(np.exp(rng.uniform(np.log(0.7), np.log(1.4))))
        c = (n - 1) / 2.0 + rng.uniform(-3, 3, 2)
        a = np.array([[z, 0.0, (n - 1) / 2.0 - z * c[0]], [0.0, z, (n - 1) / 2.0 - z * c[1]]])
        out[i] = cv2.warpAffine(out[i], a, (n, n), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REPLICATE)
        if rng.random() < 0.3:
            out[i] = cv2.GaussianBlur(out[i], (0, 0), float(rng.uniform(0.5, 1.2)))
        if rng.random() < 0.4:
            side = rng.integers(n // 8, n // 3, 2)
            u, v = rng.integers(0, n - side[0]), rng.integers(0, n - side[1])
            out[i, v:v + side[1], u:u + side[0]] = rng.integers(0, 256, 3)
    flip = rng.random(len(out)) < 0.5
    out[flip] = out[flip, :, ::-1]
    f: np.ndarray = out.astype(np.float32)
    f = f * rng.uniform(0.65, 1.35, (len(f), 1, 1, 1)) * rng.uniform(0.85, 1.15, (len(f), 1, 1, 3))
    f += rng.normal(0, 4.0, f.shape).astype(np.float32)
    shift = rng.integers(-4, 5, (len(f), 2))
    for i, (dx, dy) in enumerate(shift):
        f[i] = np.roll(f[i], (int(dy), int(dx)), axis=(0, 1))
    return np.clip(f, 0, 255).astype(np.uint8)


def train_objects(data: Any, out: str | Path, config: ObjectTrainConfig | None = None,
                  log: Callable[[str], None] | None = None,
                  extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train the embedding on an :class:`~pps_bt.perception.learned.dataset.ObjectData`,
    fit the starting memory (every class, the holdout too, from its training crops) and
    write both to ``out``. Returns the metrics (validation top-1 of the memory)."""
    torch = _torch()
    cfg = config or ObjectTrainConfig()
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(max(cfg.threads, 1))
    rng = np.random.default_rng(cfg.seed)
    t0, c0 = time.time(), time.process_time()
    classes = list(data.classes)
    val = rng.random(len(data)) < cfg.val_fraction
    trained = [c for c in classes if c != cfg.holdout]
    remap = {classes.index(c): i for i, c in enumerate(trained)}
    tr_idx = np.flatnonzero(~val & np.isin(data.labels, list(remap)))
    net = _make_net(len(trained))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=1e-4)
    steps = max(1, len(tr_idx) // cfg.batch)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.epochs * steps)
    losses = []
    y_all = np.array([remap.get(int(v), -1) for v in data.labels])
    for epoch in range(cfg.epochs):
        net.train()
        order = rng.permutation(tr_idx)
        run = []
        for s in range(steps):
            b = order[s * cfg.batch:(s + 1) * cfg.batch]
            x = torch.from_numpy(_normalise(_augment_crops(data.crops[b], rng)))
            loss = torch.nn.functional.cross_entropy(net(x), torch.from_numpy(y_all[b]))
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            run.append(float(loss.detach()))
        losses.append(float(np.mean(run)))
        if log is not None:
            log(f"epoch {epoch + 1}/{cfg.epochs} loss {losses[-1]:.4f} ({time.time() - t0:.0f} s)")
    net.eval()
    feats = embed(net, data.crops)
    memory = RLSMemory()
    for k, c in enumerate(classes):
        memory.add(c, feats[~val & (data.labels == k)])
    pred = memory.predict(feats[val])
    truth = [classes[k] for k in data.labels[val]]
    top1 = 100.0 * float(np.mean([p == t for (p, _), t in zip(pred, truth, strict=True)]))
    metrics: dict[str, Any] = {
        "loss_per_epoch": [round(v, 5) for v in losses], "classes": classes,
        "trained_classes": trained, "holdout": cfg.holdout, "val_top1_pct": top1,
        "val_crops": int(val.sum()), "train_crops": int((~val).sum()),
        "wall_s": round(time.time() - t0, 1), "cpu_s": round(time.process_time() - c0, 1),
        "recipe": dict(vars(cfg)) if hasattr(cfg, "__dict__") else {
            k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
        **(extra or {}),
    }
    state = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    mem = {k: torch.from_numpy(np.asarray(v)) if np.asarray(v).dtype.kind in "fiu"
           else v.tolist() for k, v in memory.to_arrays().items()}
    torch.save({"format": _FORMAT, "version": _VERSION, "state_dict": state,
                "memory": mem, "meta": json.dumps(metrics)}, str(out))
    return metrics
