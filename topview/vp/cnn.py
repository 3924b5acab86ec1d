"""The paper's VP regressor: grey -> 300x300 -> Canny edges -> MobileNetV2 trunk -> global average pool ->
two branches (FC 100, ReLU, dropout 0.5, FC 100, ReLU, dropout 0.5, linear) for the VP's x and y, normalised to
the image size. Trained by ``pipelines/train_vp.py``; the weights ship in ``topview/vp/weights/``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from topview.vp.types import SceneGeometry, horizontal_line_through, no_evidence

INPUT_SIZE = 300
WEIGHTS = Path(__file__).with_name("weights") / "vp_mobilenet_v2.pt"
#: the same network exported for onnxruntime (4x faster than torch on 2 cores; see benchmarks/bench_vp.py)
ONNX_WEIGHTS = WEIGHTS.with_suffix(".onnx")


def edges_300(image_bgr: np.ndarray) -> np.ndarray:
    """The model's input: uint8 Canny edge map of the 300x300 grey frame."""
    gray = image_bgr if image_bgr.ndim == 2 else cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    gray = cv2.resize(gray, (INPUT_SIZE, INPUT_SIZE), interpolation=cv2.INTER_AREA)
    return cv2.Canny(gray, 60, 160)


def build_model(num_blocks: int = 14):
    """The network (torch imported lazily: only VP training and CNN inference need it)."""
    import torch
    from torch import nn

    from topview.nn.mobilenet_v2 import IMAGENET_MEAN, IMAGENET_STD, mobilenet_v2_features, output_channels

    class VPRegressor(nn.Module):
        def __init__(self):
            super().__init__()
            self.num_blocks = num_blocks
            self.trunk = mobilenet_v2_features(num_blocks)
            c = output_channels(self.trunk)
            self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1))
            self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1))

            def branch():
                return nn.Sequential(nn.Linear(c, 100), nn.ReLU(), nn.Dropout(0.5), nn.Linear(100, 100), nn.ReLU(),
                                     nn.Dropout(0.5), nn.Linear(100, 1))

            self.head_x, self.head_y = branch(), branch()

        def normalise(self, edges_u8: torch.Tensor) -> torch.Tensor:
            """(B, 300, 300) uint8 edges -> ImageNet-normalised 3-channel input."""
            x = edges_u8.float().div(255).unsqueeze(1).expand(-1, 3, -1, -1)
            return (x - self.mean) / self.std

        def pooled(self, x: torch.Tensor, start: int = 0) -> torch.Tensor:
            for block in self.trunk[start:]:
                x = block(x)
            return x.mean(dim=(2, 3))

        def forward(self, x: torch.Tensor, start: int = 0) -> torch.Tensor:
            z = self.pooled(x, start)
            return torch.cat([self.head_x(z), self.head_y(z)], dim=1)

    return VPRegressor()


def log_cosh(pred, target):
    """Per-coordinate log-cosh loss (the paper's), numerically stable."""
    import torch

    d = pred - target
    return (d + torch.nn.functional.softplus(-2 * d) - np.log(2.0)).mean()


def load_model(weights: Path | str = WEIGHTS):
    """The trained torch network in eval mode."""
    import torch

    if not Path(weights).exists():
        raise FileNotFoundError(f"{weights}: VP model weights not found; train them with "
                                f"`python pipelines/train_vp.py` or reinstall topview")
    state = torch.load(weights, map_location="cpu", weights_only=True)
    model = build_model(int(state.pop("_num_blocks").item()))
    model.load_state_dict({k: v.float() for k, v in state.items()})
    return model.eval()


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def folded_network(model):
    """The same function as ``model(model.normalise(edges))``, with the input normalisation folded into the stem:
    the three identical, normalised channels and the stem's batch norm become one 2-channel convolution of the
    raw edges and a channel of ones (zero-padded like the normalised input, so the frame's border stays exact).
    It saves the normalisation's passes over 3 x 300 x 300 floats and a third of the stem (3-8% of the time in
    onnxruntime on 2 cores, ``benchmarks/bench_vp.py``); the outputs agree to 1e-6."""
    import torch
    import torch.nn.functional as F

    conv, bn = model.trunk[0][0], model.trunk[0][1]
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    w = conv.weight * scale.view(-1, 1, 1, 1)
    mean, std = model.mean.view(1, 3, 1, 1), model.std.view(1, 3, 1, 1)
    # normalised channel c = edges / (255 std_c) - mean_c / std_c
    stem_weight = torch.cat([(w / std).sum(1, keepdim=True) / 255, -(w * mean / std).sum(1, keepdim=True)], 1)

    class EdgesToVP(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.register_buffer("stem_weight", stem_weight.detach().clone())
            self.register_buffer("stem_bias", (bn.bias - bn.running_mean * scale).detach().clone())
            self.model = model

        def forward(self, edges):
            x = edges.float().unsqueeze(1)
            x = F.conv2d(torch.cat([x, torch.ones_like(x)], 1), self.stem_weight, self.stem_bias,
                         stride=conv.stride, padding=conv.padding).clamp(0, 6)
            return self.model(x, start=1)  # the regressor's own blocks and heads after its stem

    return EdgesToVP().eval()


def export_onnx(weights: Path | str = WEIGHTS, out: Path | str = ONNX_WEIGHTS) -> Path:
    """Export uint8 edges (B, 300, 300) -> normalised VP (B, 2) (:func:`folded_network`); the .pt's sha256
    is kept in the file's metadata so a stale export is never used."""
    import onnx
    import torch

    out = Path(out)
    torch.onnx.export(folded_network(load_model(weights)), (torch.zeros(1, INPUT_SIZE, INPUT_SIZE, dtype=torch.uint8),),
                      str(out), input_names=["edges"], output_names=["vp"],
                      dynamic_axes={"edges": {0: "b"}, "vp": {0: "b"}}, opset_version=17, dynamo=False)
    proto = onnx.load(str(out))
    onnx.helper.set_model_props(proto, {"source_sha256": _sha256(Path(weights))})
    onnx.save(proto, str(out))
    return out


class CnnVP:
    """Inference wrapper: image -> SceneGeometry (the horizon is taken level through the VP).

    ``backend``: "onnx" (onnxruntime on the exported network), "torch", or "auto": onnx when an export of these
    very weights sits beside them, else torch.
    """

    def __init__(self, weights: Path | str = WEIGHTS, threads: int | None = None, backend: str = "auto"):
        weights = Path(weights)
        if not weights.exists():
            raise FileNotFoundError(f"{weights}: VP model weights not found; train them with "
                                    f"`python pipelines/train_vp.py` or reinstall topview")
        onnx_path = weights.with_suffix(".onnx")
        if backend not in ("auto", "onnx", "torch"):
            raise ValueError(f"unknown CNN backend {backend!r}; choose auto, onnx or torch")
        self.backend = "torch"
        if backend in ("auto", "onnx"):
            session = _onnx_session(onnx_path, weights, threads)
            if session is not None:
                self._session, self.backend = session, "onnx"
            elif backend == "onnx":
                raise FileNotFoundError(f"{onnx_path}: no ONNX export of {weights.name} (or a stale one); run "
                                        f"`python pipelines/train_vp.py --export-onnx`")
        if self.backend == "torch":
            import torch

            self.model = load_model(weights)
            if threads:
                torch.set_num_threads(threads)
            self._torch = torch

    def predict_normalised(self, edges: np.ndarray) -> np.ndarray:
        """(B, 300, 300) uint8 edges -> (B, 2) VP / image size."""
        edges = np.ascontiguousarray(edges, dtype=np.uint8)
        if self.backend == "onnx":
            return self._session.run(None, {"edges": edges})[0]
        with self._torch.inference_mode():
            return self.model(self.model.normalise(self._torch.from_numpy(edges))).numpy()

    def estimate(self, image_bgr: np.ndarray) -> SceneGeometry:
        h, w = image_bgr.shape[:2]
        edges = edges_300(image_bgr)
        density = float((edges > 0).mean())
        if density < 0.002:
            return no_evidence(w, h, "cnn", f"edge-free frame ({density:.2%} edge pixels)")
        xy = self.predict_normalised(edges[None])[0] * [w, h]
        # The regressor has no notion of its own error: a fixed, modest confidence, lower for sparse edges.
        confidence = float(np.clip(density / 0.03, 0, 1) * 0.4)
        return SceneGeometry(xy, horizontal_line_through(xy), "cnn", confidence, {"edge_density": density})


def _onnx_session(path: Path, weights: Path, threads: int | None):
    """An onnxruntime session of ``path`` if it exists and was exported from ``weights``, else None."""
    if not path.exists():
        return None
    import onnxruntime as ort

    options = ort.SessionOptions()
    if threads:
        options.intra_op_num_threads = threads
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    meta = session.get_modelmeta().custom_metadata_map
    return session if meta.get("source_sha256") == _sha256(weights) else None
