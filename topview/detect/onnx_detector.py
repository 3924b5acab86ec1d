"""onnxruntime detectors: YOLOX, Ultralytics-style YOLO (v5 / v8 / 11) and FastestDet exports.

Each model family has an adapter (preprocess + decode) at this edge; the rest of topview only sees Detections.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from topview.detect.base import nms_per_class
from topview.types import Detections

#: NMS group of each road-user class: person 0, bicycle 1, every motor vehicle 2.
NMS_GROUP = np.array([0, 1, 2, 2, 2, 2])


@dataclass(frozen=True)
class _Letterbox:
    """How a frame was placed into the network input: input = frame * scale + (pad_x, pad_y)."""

    scale_x: float
    scale_y: float
    pad_x: float
    pad_y: float


def _letterbox(image: np.ndarray, size: tuple[int, int], centred: bool) -> tuple[np.ndarray, _Letterbox]:
    h, w = image.shape[:2]
    in_w, in_h = size
    scale = min(in_w / w, in_h / h)
    new_w, new_h = round(w * scale), round(h * scale)
    canvas = np.full((in_h, in_w, 3), 114, dtype=np.uint8)
    pad_x = (in_w - new_w) // 2 if centred else 0
    pad_y = (in_h - new_h) // 2 if centred else 0
    canvas[pad_y:pad_y + new_h, pad_x:pad_x + new_w] = cv2.resize(image, (new_w, new_h),
                                                                  interpolation=cv2.INTER_LINEAR)
    return canvas, _Letterbox(new_w / w, new_h / h, pad_x, pad_y)


def _yolox_grid(in_w: int, in_h: int, strides=(8, 16, 32)) -> tuple[np.ndarray, np.ndarray]:
    grids, expanded = [], []
    for s in strides:
        gy, gx = np.meshgrid(np.arange(in_h // s), np.arange(in_w // s), indexing="ij")
        grids.append(np.stack([gx, gy], -1).reshape(-1, 2))
        expanded.append(np.full((grids[-1].shape[0], 1), s))
    return np.concatenate(grids).astype(np.float32), np.concatenate(expanded).astype(np.float32)


def _with_input_size(path: Path, size: tuple[int, int]) -> bytes:
    """The model re-declared for a (width, height) input; only valid for graphs whose reshapes are dynamic
    (YOLOX's are: its head reshapes to (1, 85, -1))."""
    import onnx  # lazy: only needed to resize a model's input

    width, height = size
    if width % 32 or height % 32:
        raise ValueError(f"input_size {size}: width and height must be multiples of 32")
    model = onnx.load(str(path))
    dims = model.graph.input[0].type.tensor_type.shape.dim
    dims[2].dim_value, dims[3].dim_value = height, width
    del model.graph.value_info[:]
    for out in model.graph.output:
        for d in out.type.tensor_type.shape.dim:
            d.dim_param = "n"
    return model.SerializeToString()


#: rows (columns) of letterbox grey kept beyond a frame that does not fill its input's side (``fit_input``), for the
#: context the network was exported with. None is enough to leave its scores alone: two JamCam frames side by side
#: (704x288) at 416x256 score 1.5% higher in the median than on the whole square, with the same boxes (IoU 0.99),
#: and on JamCam's 352x288 12 rows (416x352) lowered people's scores 1.6% and moved vehicle MOTA on the labelled
#: clips from 0.446 to 0.455, 44 rows (416x384) to 0.437, where a grey level of 110 or 118 instead of 114 gives
#: 0.446 / 0.445. So fitting is not the default; at 64 JamCam keeps the whole square and a 1080p frame at 960
#: runs at 960x608 in 0.65x the time
FIT_MARGIN_PX = 64


def _fitted_hw(export_hw: tuple[int, int], frame_hw: tuple[int, int]) -> tuple[int, int]:
    """The (height, width) input that holds a frame at the scale ``export_hw`` gives it and a margin of letterbox
    grey (:data:`FIT_MARGIN_PX`), rounded up to YOLOX's stride of 32: the rest of the padding is cut. The same
    scale, so the same boxes (their scores about 1.5% apart), on fewer pixels (a 1920x1080 frame at 960 runs at
    960x608, 0.65x the time)."""
    (in_h, in_w), (h, w) = export_hw, frame_hw
    scale = min(in_w / w, in_h / h)

    def side(frame_px, input_px):
        filled = round(frame_px * scale)
        return input_px if filled >= input_px else min(input_px, -(-(filled + FIT_MARGIN_PX) // 32) * 32)

    return side(h, in_h), side(w, in_w)


class OnnxDetector:
    """A COCO detector run by onnxruntime, reporting the six road-user classes only.

    Args:
        model_path: the ``.onnx`` file.
        kind: ``yolox`` | ``ultralytics`` | ``fastestdet`` (how to pre-process and decode).
        score_threshold: boxes below this score are dropped (keep it low for ByteTrack's second stage).
        nms_iou: IoU above which a lower-scored box of the same class is suppressed.
        batch_size: frames per call to :meth:`detect` from the pipeline.
        threads: onnxruntime intra-op threads (default: all cores).
        input_size: (width, height) to run a fully convolutional model at instead of its exported size, e.g.
            a larger input for 1080p frames; multiples of 32. The export's 416 enlarges JamCam's 352x288 1.18x;
            ``(352, 352)`` keeps its own scale, which tracks vehicles better (MOTA 0.480 against 0.446 on the
            labelled clips) in 0.6-0.7x the time but loses small people (1,001 person boxes over 0.3 against
            1,220 on the 12 real clips), so it is not the default.
        fit_input: run a YOLOX model on only the part of its input a batch's frames fill and a margin
            (:func:`_fitted_hw`): the size sets the scale, the frames' shape the pixels; scores move about 1.5%
            (:data:`FIT_MARGIN_PX`), so off by default.
        merge_vehicle_classes: suppress overlapping car / bus / truck / motorcycle boxes against each other (one
            van is often scored both "car" and "truck"); people and bicycles stay separate, so a cyclist keeps
            both boxes.
    """

    def __init__(self, model_path: Path | str, kind: str = "yolox", score_threshold: float = 0.1,
                 nms_iou: float = 0.45, batch_size: int = 8, threads: int | None = None,
                 input_size: tuple[int, int] | None = None, merge_vehicle_classes: bool = True,
                 fit_input: bool = False):
        import onnxruntime as ort  # lazy: heavy import

        if kind not in ("yolox", "ultralytics", "fastestdet"):
            raise ValueError(f"unknown detector kind {kind!r}; expected yolox, ultralytics or fastestdet")
        if input_size is not None and kind != "yolox":
            # FastestDet's and the Ultralytics exports' reshapes are fixed to their grid: onnxruntime fails in
            # the first Reshape / Concat at any other size
            raise ValueError(f"{model_path}: input_size {input_size} is only supported for yolox models; "
                             f"{kind} models run at their exported size")
        self.model_path = Path(model_path)
        self.kind = kind
        self.name = self.model_path.stem
        self.score_threshold = float(score_threshold)
        self.nms_iou = float(nms_iou)
        self.batch_size = int(batch_size)
        self.merge_vehicle_classes = merge_vehicle_classes
        options = ort.SessionOptions()
        # TOPVIEW_THREADS: set by the batch engines so N workers share the cores instead of each taking all
        options.intra_op_num_threads = threads or int(os.environ.get("TOPVIEW_THREADS") or 0) or os.cpu_count() or 1
        options.inter_op_num_threads = 1
        self._options, self.fit_input = options, fit_input
        model = str(self.model_path) if input_size is None else _with_input_size(self.model_path, input_size)
        try:
            self.session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types
            raise ValueError(f"{self.model_path}: onnxruntime cannot load this model: {err}") from None
        inp = self.session.get_inputs()[0]
        self._input_name = inp.name
        shape = inp.shape
        #: the input size that sets the scale; ``input_hw`` is the one the current session runs at
        self.export_hw = self.input_hw = (int(shape[2]), int(shape[3]))
        self._fixed_batch = isinstance(shape[0], int)
        self._sessions = {self.input_hw: self.session}
        if kind == "yolox":
            self._grid, self._strides = _yolox_grid(self.input_hw[1], self.input_hw[0])

    def _fit_to(self, images: Sequence[np.ndarray]) -> None:
        """Run YOLOX at the smallest input that holds every frame of the batch at the export's scale (one
        session per input size, made once: about 40 ms)."""
        if self.kind != "yolox" or not self.fit_input:
            return
        fits = [_fitted_hw(self.export_hw, im.shape[:2]) for im in images]
        hw = (max(f[0] for f in fits), max(f[1] for f in fits))
        if hw == self.input_hw:
            return
        if hw not in self._sessions:
            import onnxruntime as ort

            self._sessions[hw] = ort.InferenceSession(_with_input_size(self.model_path, hw[::-1]), self._options,
                                                      providers=["CPUExecutionProvider"])
        self.session, self.input_hw = self._sessions[hw], hw
        self._grid, self._strides = _yolox_grid(hw[1], hw[0])

    # -- pre-processing -------------------------------------------------------------------------------------
    def _prepare(self, image: np.ndarray) -> tuple[np.ndarray, _Letterbox]:
        in_h, in_w = self.input_hw
        if self.kind == "fastestdet":
            h, w = image.shape[:2]
            tensor = cv2.resize(image, (in_w, in_h), interpolation=cv2.INTER_LINEAR).astype(np.float32) / 255.0
            return tensor.transpose(2, 0, 1), _Letterbox(in_w / w, in_h / h, 0, 0)
        if self.kind == "yolox":
            canvas, box = _letterbox(image, (in_w, in_h), centred=False)
            return canvas.astype(np.float32).transpose(2, 0, 1), box
        canvas, box = _letterbox(image, (in_w, in_h), centred=True)
        return (canvas[..., ::-1].astype(np.float32) / 255.0).transpose(2, 0, 1), box

    def _run(self, batch: np.ndarray) -> np.ndarray:
        if self._fixed_batch:
            return np.concatenate([self.session.run(None, {self._input_name: batch[i:i + 1]})[0]
                                   for i in range(len(batch))])
        return self.session.run(None, {self._input_name: batch})[0]

    # -- decoding: raw tensor of one image -> (cxcywh in input px, 80 class scores) --------------------------
    def _decode(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.kind == "yolox":
            xy = (raw[:, :2] + self._grid) * self._strides
            wh = np.exp(raw[:, 2:4]) * self._strides
            return np.column_stack([xy, wh]), raw[:, 4:5] * raw[:, 5:]
        if self.kind == "fastestdet":
            in_h, in_w = self.input_hw
            c, gh, gw = raw.shape
            gy, gx = np.meshgrid(np.arange(gh), np.arange(gw), indexing="ij")
            cx = (gx + np.tanh(raw[1])) / gw * in_w
            cy = (gy + np.tanh(raw[2])) / gh * in_h
            w = 1 / (1 + np.exp(-raw[3])) * in_w
            h = 1 / (1 + np.exp(-raw[4])) * in_h
            boxes = np.stack([cx, cy, w, h], -1).reshape(-1, 4)
            obj = raw[0].reshape(-1, 1)
            cls = raw[5:].reshape(80, -1).T
            return boxes, (obj ** 0.6) * (cls ** 0.4)
        # Ultralytics: v8 / 11 give (84, N) with no objectness; v5 gives (N, 85) with objectness.
        if raw.shape[0] in (84, 85) and raw.shape[1] > raw.shape[0]:
            raw = raw.T
        if raw.shape[1] == 85:
            return raw[:, :4], raw[:, 4:5] * raw[:, 5:]
        return raw[:, :4], raw[:, 4:]

    def detect(self, images_bgr: Sequence[np.ndarray], frame_indices: Sequence[int]) -> Detections:
        """Detect road users in a batch of frames; boxes in each frame's own pixels."""
        if len(images_bgr) != len(frame_indices):
            raise ValueError(f"{len(images_bgr)} images but {len(frame_indices)} frame indices")
        if not len(images_bgr):
            return Detections.empty()
        self._fit_to(images_bgr)
        prepared = [self._prepare(im) for im in images_bgr]
        raw = self._run(np.stack([p[0] for p in prepared]))
        parts = []
        for k, (frame_index, image) in enumerate(zip(frame_indices, images_bgr)):
            cxcywh, scores80 = self._decode(raw[k])
            # Keep only the six road-user classes, best class per box.
            ours = scores80[:, [0, 1, 2, 3, 5, 7]]
            class_id = ours.argmax(1)
            score = ours[np.arange(len(ours)), class_id]
            sel = score >= self.score_threshold
            cxcywh, class_id, score = cxcywh[sel], class_id[sel], score[sel]
            box = prepared[k][1]
            xyxy = np.column_stack([cxcywh[:, :2] - cxcywh[:, 2:] / 2, cxcywh[:, :2] + cxcywh[:, 2:] / 2])
            xyxy = (xyxy - [box.pad_x, box.pad_y, box.pad_x, box.pad_y]) / [box.scale_x, box.scale_y,
                                                                               box.scale_x, box.scale_y]
            h, w = image.shape[:2]
            xyxy = np.clip(xyxy, 0, [w, h, w, h])
            group = NMS_GROUP[class_id] if self.merge_vehicle_classes else class_id
            keep = nms_per_class(xyxy, score, group, self.score_threshold, self.nms_iou)
            parts.append(Detections(np.full(len(keep), frame_index), xyxy[keep], score[keep], class_id[keep]))
        return Detections.concatenate(parts)
