"""Learned 2D keypoint detectors: the shipped network, or any ONNX pose model.

Every network runs through ONNX: :class:`OnnxKeypoints` takes an ONNX heatmap model
(a file or its bytes) and a :class:`ModelSpec` saying how to feed it and read it
(input size, normalisation, whether the maps are logits, which keypoint layout:
``"pps"`` for :data:`~pps_bt.perception.keypoints.KEYPOINT_NAMES`, ``"coco17"`` for the
17 COCO keypoints), and runs it with ONNX Runtime (default) or OpenCV's DNN module.
:class:`LearnedKeypoints` is the shipped network (``pps_bt/perception/weights/
keypoints.pt``, :mod:`~pps_bt.perception.learned.keypoint_net`) exported to ONNX in
memory once per process and run the same way; ``engine="torch"`` runs the torch module
itself (the reference the ONNX path is tested against).

COCO keypoints become ours (:func:`coco_to_pps`): ``head`` is the mean of the ears
(both seen), else of the eyes and nose seen; ``shoulder_center`` the shoulders'
midpoint; the others by name; a derived keypoint's confidence is the lowest of those it
comes from. A model exported by :func:`export_onnx` carries its spec in the ONNX file's
metadata (``pps_bt.spec``), so ``OnnxKeypoints("model.onnx")`` needs nothing else.

One person per image (the simulated partner): the peak of each map. A keypoint whose
confidence is under ``min_confidence`` (0.05), decoded outside the image (a padded
model's peak beyond the edge: the joint is out of view) or within the spec's
``edge_margin_px`` of the edge is not reported; reported ones below the lifting's 0.7
are seen but not lifted.
"""

from __future__ import annotations

import functools
import io
import json
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from pps_bt.errors import ConfigurationError
from pps_bt.perception.keypoints import KEYPOINT_NAMES, Keypoints2D, image_fault, within_image
from pps_bt.perception.learned.errors import WeightsError
from pps_bt.robot.backend import CameraFrame

__all__ = ["COCO17_NAMES", "DEFAULT_WEIGHTS", "LearnedKeypoints", "ModelSpec",
           "OnnxKeypoints", "coco_to_pps", "default_weights", "export_onnx"]

COCO17_NAMES: tuple[str, ...] = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")
"""The COCO keypoint order (what most published pose models output)."""

DEFAULT_WEIGHTS = "keypoints.pt"
"""The shipped weight file's name in ``pps_bt/perception/weights``."""


def default_weights() -> Path:
    """The shipped keypoint weights (a file inside the installed package)."""
    return Path(str(resources.files("pps_bt.perception") / "weights" / DEFAULT_WEIGHTS))


@dataclass(frozen=True)
class ModelSpec:
    """How to run an ONNX heatmap pose model.

    Attributes:
        input_size: (width, height) the image is resized to [px] (``cv2.INTER_AREA``).
        mean, std: per-channel normalisation of the 0-1 image: ``(x - mean) / std``.
        channel_order: ``"RGB"`` or ``"BGR"`` (what the model was trained on).
        layout: ``"pps"`` (outputs :data:`KEYPOINT_NAMES` in order) or ``"coco17"``.
        logits: the maps are logits (a sigmoid makes them confidences) rather than
            confidences already.
        calibration: confidences are multiplied by this (clipped to 1).
        output: which output holds the (1, K, h, w) maps (index).
        pad: the model pads its input by this on every side [input px] and its maps
            cover the padded input (:class:`~pps_bt.perception.learned.keypoint_net.
            KeypointNet`'s ``pad``): a peak in the padding is a joint out of view.
        edge_margin_px: keypoints decoded this close to the image's edge, or outside
            it, are not reported [px of the source image].
    """

    input_size: tuple[int, int] = (160, 120)
    mean: tuple[float, float, float] = (0.45, 0.42, 0.40)
    std: tuple[float, float, float] = (0.25, 0.25, 0.25)
    channel_order: Literal["RGB", "BGR"] = "RGB"
    layout: Literal["pps", "coco17"] = "pps"
    logits: bool = True
    calibration: float = 1.0
    output: int = 0
    pad: int = 0
    edge_margin_px: float = 0.0

    def __post_init__(self) -> None:
        w, h = self.input_size
        if w < 8 or h < 8:
            raise ConfigurationError(f"input_size {self.input_size} must be at least 8 x 8 px")
        if self.layout not in ("pps", "coco17"):
            raise ConfigurationError(f"layout {self.layout!r}: 'pps' or 'coco17'")
        if self.channel_order not in ("RGB", "BGR"):
            raise ConfigurationError(f"channel_order {self.channel_order!r}: 'RGB' or 'BGR'")
        if not (np.isfinite(self.calibration) and self.calibration > 0):
            raise ConfigurationError(f"calibration {self.calibration} must be > 0")
        if min(self.std) <= 0:
            raise ConfigurationError(f"std {self.std} must be > 0")
        if self.pad < 0 or not (np.isfinite(self.edge_margin_px) and self.edge_margin_px >= 0):
            raise ConfigurationError(f"pad {self.pad} and edge_margin_px "
                                     f"{self.edge_margin_px} must be >= 0")
        object.__setattr__(self, "input_size", (int(w), int(h)))

    @property
    def names(self) -> tuple[str, ...]:
        """The keypoints the model's maps are, in order."""
        return KEYPOINT_NAMES if self.layout == "pps" else COCO17_NAMES

    def to_json(self) -> str:
        """The spec as JSON (what :func:`export_onnx` stores in the model's metadata)."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> ModelSpec:
        """The inverse of :meth:`to_json`."""
        d = json.loads(text)
        for key in ("input_size", "mean", "std"):
            d[key] = tuple(d[key])
        return cls(**d)


def coco_to_pps(uv: np.ndarray, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """COCO-17 keypoints (17, 2) [px] and confidences (17,) -> ours (14, 2), (14,)
    (see the module docstring); a keypoint that cannot be derived has confidence 0."""
    idx = {n: i for i, n in enumerate(COCO17_NAMES)}
    out_uv = np.zeros((len(KEYPOINT_NAMES), 2))
    out_c = np.zeros(len(KEYPOINT_NAMES))
    seen = conf > 0.05
    for k, name in enumerate(KEYPOINT_NAMES):
        if name == "head":
            ears = [idx["left_ear"], idx["right_ear"]]
            face = [i for i in (idx["nose"], idx["left_eye"], idx["right_eye"]) if seen[i]]
            src = ears if seen[ears].all() else face
        elif name == "shoulder_center":
            src = [idx["left_shoulder"], idx["right_shoulder"]]
        else:
            src = [idx[name]]
        if src:
            out_uv[k] = uv[src].mean(axis=0)
            out_c[k] = conf[src].min()
    return out_uv, out_c


def _decode(maps: np.ndarray, spec: ModelSpec, image_size: tuple[int, int]
            ) -> tuple[np.ndarray, np.ndarray]:
    """One image's (K, h, w) maps -> uv (K, 2) [px of the source image, (W, H) =
    ``image_size``] and confidence (K,): the peak refined by a parabola through its log
    neighbours (:func:`~pps_bt.perception.learned.keypoint_net.decode_heatmaps`), the
    maps covering the model's input padded by ``spec.pad``."""
    from pps_bt.perception.learned.keypoint_net import STRIDE, decode_heatmaps

    uv, conf = decode_heatmaps(maps[None], spec.calibration, spec.logits)
    cells = (uv[0] + 0.5) / STRIDE                 # back to cell units
    (w_in, h_in), p = spec.input_size, spec.pad
    W, H = image_size
    in_per_cell = np.array([(w_in + 2 * p) / maps.shape[2], (h_in + 2 * p) / maps.shape[1]])
    scale = np.array([W / w_in, H / h_in])
    return (cells * in_per_cell - p) * scale - 0.5, conf[0]


class OnnxKeypoints:
    """A :class:`~pps_bt.perception.keypoints.KeypointDetector` running an ONNX heatmap
    pose model (see the module docstring).

    Args:
        model: path of a ``.onnx`` file, or its bytes.
        spec: how to run it; None: the spec stored in the file's metadata (a model
            written by :func:`export_onnx`), else the default :class:`ModelSpec`.
        engine: ``"onnxruntime"`` or ``"opencv"`` (``cv2.dnn``).
        threads: CPU threads of the ONNX Runtime session.
        min_confidence: keypoints under this are not reported.
        person: the person id the detections carry.

    Raises:
        WeightsError: the file is missing or not a model the engine can load.
    """

    def __init__(self, model: str | Path | bytes, spec: ModelSpec | None = None,
                 engine: Literal["onnxruntime", "opencv"] = "onnxruntime", threads: int = 1,
                 min_confidence: float = 0.05, person: str = "person_0") -> None:
        if engine not in ("onnxruntime", "opencv"):
            raise ConfigurationError(f"engine {engine!r}: 'onnxruntime' or 'opencv'")
        if not 0.0 <= min_confidence <= 1.0:
            raise ConfigurationError(f"min_confidence {min_confidence} must be in [0, 1]")
        if isinstance(model, bytes):
            data, where = model, "<bytes>"
        else:
            where = str(model)
            try:
                data = Path(model).read_bytes()
            except OSError as exc:
                raise WeightsError(f"ONNX model {model} cannot be read ({exc})") from None
        self.engine = engine
        self.min_confidence = float(min_confidence)
        self.person = person
        stored = _stored_spec(data, where)
        self.spec = spec or stored or ModelSpec()
        self._run = (_ort_runner(data, where, threads) if engine == "onnxruntime"
                     else _cv_runner(data, where))
        # (x / 255 - mean) / std as one affine map of the 0-255 values, per channel
        self._mean = (255.0 * np.asarray(self.spec.mean, np.float32)).reshape(1, 3, 1, 1)
        self._scale = (1.0 / (255.0 * np.asarray(self.spec.std, np.float32))).reshape(
            1, 3, 1, 1)

    def _raw(self, image: np.ndarray) -> np.ndarray:
        """The model's (K, h, w) output maps (logits or confidences, as the spec says)."""
        w, h = self.spec.input_size
        im = image if image.shape[:2] == (h, w) else cv2.resize(
            image, (w, h), interpolation=cv2.INTER_AREA)
        if self.spec.channel_order == "BGR":
            im = im[..., ::-1]
        x = (im.transpose(2, 0, 1)[None].astype(np.float32) - self._mean) * self._scale
        out = self._run(x)[self.spec.output]
        maps: np.ndarray = np.asarray(out, dtype=np.float32)[0]
        return maps

    def heatmaps(self, image: np.ndarray) -> np.ndarray:
        """The model's (K, h, w) maps in [0, 1] for one (H, W, 3) uint8 RGB image."""
        maps = self._raw(image)
        if self.spec.logits:
            maps = 1.0 / (1.0 + np.exp(-np.clip(maps, -30.0, 30.0)))
        return maps

    def keypoints(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``uv`` (14, 2) [px] and ``confidence`` (14,) of :data:`KEYPOINT_NAMES` in one
        (H, W, 3) uint8 RGB image (no filtering)."""
        maps = self._raw(image)
        H, W = image.shape[:2]
        uv, conf = _decode(maps, self.spec, (W, H))
        if self.spec.layout == "coco17":
            uv, conf = coco_to_pps(uv, conf)
        return uv, conf

    def detect(self, frame: CameraFrame) -> list[Keypoints2D]:
        """The person's keypoints in ``frame`` (empty for an unusable image)."""
        return _detect(self.keypoints, frame, self.min_confidence, self.person,
                       self.spec.edge_margin_px)


def _stored_spec(data: bytes, where: str) -> ModelSpec | None:
    import onnx

    try:
        model = onnx.load_model_from_string(data)
    except Exception as exc:  # noqa: BLE001 - protobuf raises DecodeError and others
        raise WeightsError(f"{where} is not an ONNX model ({type(exc).__name__})") from None
    for prop in model.metadata_props:
        if prop.key == "pps_bt.spec":
            try:
                return ModelSpec.from_json(prop.value)
            except (ValueError, TypeError, KeyError) as exc:
                raise WeightsError(f"{where}: its pps_bt.spec metadata is malformed ({exc})"
                                   ) from None
    return None


def _ort_runner(data: bytes, where: str, threads: int) -> Any:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = max(int(threads), 1)
    opts.inter_op_num_threads = 1
    try:
        session = ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - ORT raises its own exception types
        raise WeightsError(f"ONNX Runtime cannot load {where}: {str(exc)[:300]}") from None
    name = session.get_inputs()[0].name
    return lambda x: session.run(None, {name: x})


def _cv_runner(data: bytes, where: str) -> Any:
    try:
        net = cv2.dnn.readNetFromONNX(np.frombuffer(data, np.uint8))
    except cv2.error as exc:
        raise WeightsError(f"OpenCV's DNN module cannot load {where}: {str(exc)[:300]}") from None
    names = net.getUnconnectedOutLayersNames()

    def run(x: np.ndarray) -> list[np.ndarray]:
        net.setInput(x)
        return list(net.forward(names))

    return run


def export_onnx(net: Any, path: str | Path | None = None, spec: ModelSpec | None = None
                ) -> bytes:
    """Export a :class:`~pps_bt.perception.learned.keypoint_net.KeypointNet` to ONNX
    (opset 17, input ``image`` (1, 3, H, W), output ``heatmaps`` logits), its
    :class:`ModelSpec` in the metadata; written to ``path`` when given. Returns the bytes."""
    import onnx
    import torch

    from pps_bt.perception.learned.keypoint_net import INPUT_SIZE

    spec = spec or ModelSpec()
    w, h = INPUT_SIZE
    spec = replace(spec, pad=int(getattr(net, "pad", 0)))
    buf = io.BytesIO()
    net.eval()
    with warnings.catch_warnings():  # the TorchScript exporter's deprecation notices
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", UserWarning)
        torch.onnx.export(net, (torch.zeros(1, 3, h, w),), buf,  # type: ignore[arg-type]
                          input_names=["image"], output_names=["heatmaps"], opset_version=17,
                          dynamo=False)
    model = onnx.load_model_from_string(buf.getvalue())
    prop = model.metadata_props.add()
    prop.key, prop.value = "pps_bt.spec", spec.to_json()
    data: bytes = model.SerializeToString()
    if path is not None:
        Path(path).write_bytes(data)
    return data


@functools.lru_cache(maxsize=4)
def _exported(path: str, mtime_ns: int) -> tuple[bytes, str]:
    from pps_bt.perception.learned.keypoint_net import load_weights

    net, meta = load_weights(path)
    spec = ModelSpec(calibration=float(meta.get("confidence_calibration", 1.0)),
                     edge_margin_px=float(meta.get("edge_margin_px", 0.0)))
    return export_onnx(net, spec=spec), json.dumps(meta)


def _detect(keypoints: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
            frame: CameraFrame, min_confidence: float, person: str,
            edge_margin_px: float = 0.0) -> list[Keypoints2D]:
    """One detector's :meth:`detect`: ``keypoints(image)`` filtered at ``min_confidence``
    and to those at least ``edge_margin_px`` inside the image [px]."""
    if not isinstance(frame, CameraFrame):
        raise ConfigurationError(f"detect needs a CameraFrame, got {type(frame).__name__}")
    if image_fault(frame.image) is not None:
        return []
    uv, conf = keypoints(frame.image)
    h, w = frame.image.shape[:2]
    keep = np.flatnonzero((conf >= min_confidence) & within_image(uv, (w, h), edge_margin_px))
    if keep.size == 0:
        return []
    return [Keypoints2D(person, tuple(KEYPOINT_NAMES[i] for i in keep), uv[keep],
                        conf[keep], frame.name, frame.time)]


@dataclass
class _Torch:
    net: Any
    calibration: float
    names: tuple[str, ...] = field(default=KEYPOINT_NAMES)


class LearnedKeypoints:
    """The shipped keypoint network as a detector (see the module docstring).

    Args:
        weights: a weight file (``pps-bt train keypoints --out FILE``); None: the
            shipped one (:func:`default_weights`).
        engine: ``"onnxruntime"`` (default; the fast path), ``"opencv"`` or ``"torch"``
            (the reference).
        threads: CPU threads for inference.
        min_confidence: keypoints under this are not reported.

    Attributes:
        meta: the weight file's training metrics and provenance.
        edge_margin_px: keypoints this close to the image's edge are not reported [px]
            (the weight file's ``edge_margin_px``, calibrated on its validation frames).

    Raises:
        WeightsError: the weight file is missing, damaged or for another network.
    """

    def __init__(self, weights: str | Path | None = None,
                 engine: Literal["onnxruntime", "opencv", "torch"] = "onnxruntime",
                 threads: int = 1, min_confidence: float = 0.05) -> None:
        path = Path(weights) if weights is not None else default_weights()
        if not path.is_file():
            raise WeightsError(
                f"keypoint weights {path} not found; train them with `pps-bt train keypoints "
                f"--data DIR --out {path}` (the package ships {DEFAULT_WEIGHTS})")
        self.path = path
        self.engine = engine
        self.min_confidence = float(min_confidence)
        self._torch: _Torch | None = None
        self._onnx: OnnxKeypoints | None = None
        if engine == "torch":
            import torch

            from pps_bt.perception.learned.keypoint_net import load_weights

            torch.set_num_threads(max(int(threads), 1))
            net, self.meta = load_weights(path)
            self._torch = _Torch(net, float(self.meta.get("confidence_calibration", 1.0)))
            self.edge_margin_px = float(self.meta.get("edge_margin_px", 0.0))
        elif engine in ("onnxruntime", "opencv"):
            data, meta = _exported(str(path.resolve()), path.stat().st_mtime_ns)
            self.meta = json.loads(meta)
            self._onnx = OnnxKeypoints(data, engine=engine, threads=threads,
                                       min_confidence=min_confidence)
            self.edge_margin_px = self._onnx.spec.edge_margin_px
        else:
            raise ConfigurationError(f"engine {engine!r}: 'onnxruntime', 'opencv' or 'torch'")

    def keypoints(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``uv`` (14, 2) [px] and ``confidence`` (14,) in one (240, 320, 3) uint8 RGB
        image, unfiltered."""
        if self._onnx is not None:
            return self._onnx.keypoints(image)
        assert self._torch is not None
        import torch

        from pps_bt.perception.learned.keypoint_net import decode_heatmaps, preprocess

        with torch.no_grad():
            heat = torch.sigmoid(self._torch.net(torch.from_numpy(preprocess(image)))).numpy()
        uv, conf = decode_heatmaps(heat, self._torch.calibration, pad=self._torch.net.pad)
        h, w = image.shape[:2]
        scale = np.array([w / 320.0, h / 240.0])
        return (uv[0] + 0.5) * scale - 0.5, conf[0]

    def detect(self, frame: CameraFrame) -> list[Keypoints2D]:
        """The person's keypoints in ``frame`` (empty for an unusable image)."""
        return _detect(self.keypoints, frame, self.min_confidence, "person_0", self.edge_margin_px)
