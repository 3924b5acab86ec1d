"""Appearance embeddings for DeepSORT: crops -> L2-normalised MobileNetV2 (ImageNet) features."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


class MobileNetEmbedder:
    """Embed detection crops with the ImageNet MobileNetV2 trunk (global-average pooled).

    Args:
        weights: the ``mobilenet_v2_imagenet_features.pt`` state_dict.
        crop_size: square side the crops are resized to (small: JamCam vehicles are tens of pixels).
        num_blocks: trunk depth used (19 = full; fewer is faster).
    """

    def __init__(self, weights: Path | str, crop_size: int = 64, num_blocks: int = 14, threads: int | None = None):
        import torch  # lazy

        from topview.nn.mobilenet_v2 import IMAGENET_MEAN, IMAGENET_STD, load_imagenet_features

        self._torch = torch
        if threads:
            torch.set_num_threads(threads)
        self.net = load_imagenet_features(weights, num_blocks).eval()
        self.crop_size = crop_size
        self._mean = np.array(IMAGENET_MEAN, dtype=np.float32) * 255
        self._std = np.array(IMAGENET_STD, dtype=np.float32) * 255

    def __call__(self, image_bgr: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        """(N, D) unit-norm features of the N boxes in one frame."""
        xyxy = np.asarray(xyxy, dtype=float).reshape(-1, 4)
        if not len(xyxy):
            return np.zeros((0, 0), dtype=np.float32)
        h, w = image_bgr.shape[:2]
        boxes = np.clip(np.round(xyxy), 0, [w, h, w, h]).astype(int)
        crops = []
        for x1, y1, x2, y2 in boxes:  # one crop per box; resizing has no batched form in OpenCV
            x2, y2 = max(x2, x1 + 1), max(y2, y1 + 1)
            crops.append(cv2.resize(image_bgr[y1:y2, x1:x2], (self.crop_size, self.crop_size)))
        batch = (np.stack(crops)[..., ::-1].astype(np.float32) - self._mean) / self._std
        with self._torch.inference_mode():
            feats = self.net(self._torch.from_numpy(np.ascontiguousarray(batch.transpose(0, 3, 1, 2))))
            feats = feats.mean(dim=(2, 3)).numpy()
        return feats / np.maximum(np.linalg.norm(feats, axis=1, keepdims=True), 1e-9)
