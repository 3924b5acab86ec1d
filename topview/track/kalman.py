"""A constant-velocity Kalman filter on boxes as (cx, cy, aspect, height), batched over tracks.

The noise model follows SORT / DeepSORT / ByteTrack: process and measurement noise scale with box height.
"""

from __future__ import annotations

import numpy as np

_STD_POS = 1.0 / 20
_STD_VEL = 1.0 / 160
_F = np.eye(8)
_F[:4, 4:] = np.eye(4)
_H = np.eye(4, 8)


def xyxy_to_xyah(xyxy: np.ndarray) -> np.ndarray:
    xyxy = np.asarray(xyxy, dtype=float).reshape(-1, 4)
    w = np.maximum(xyxy[:, 2] - xyxy[:, 0], 1e-6)
    h = np.maximum(xyxy[:, 3] - xyxy[:, 1], 1e-6)
    return np.column_stack([(xyxy[:, 0] + xyxy[:, 2]) / 2, (xyxy[:, 1] + xyxy[:, 3]) / 2, w / h, h])


def xyah_to_xyxy(xyah: np.ndarray) -> np.ndarray:
    xyah = np.asarray(xyah, dtype=float).reshape(-1, xyah.shape[-1])
    w = xyah[:, 2] * xyah[:, 3]
    return np.column_stack([xyah[:, 0] - w / 2, xyah[:, 1] - xyah[:, 3] / 2,
                            xyah[:, 0] + w / 2, xyah[:, 1] + xyah[:, 3] / 2])


def initiate(measurement: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """State means (N, 8) and covariances (N, 8, 8) for new tracks from xyah measurements (N, 4)."""
    z = np.asarray(measurement, dtype=float).reshape(-1, 4)
    mean = np.column_stack([z, np.zeros_like(z)])
    h = z[:, 3]
    std = np.column_stack([2 * _STD_POS * h, 2 * _STD_POS * h, np.full_like(h, 1e-2), 2 * _STD_POS * h,
                           10 * _STD_VEL * h, 10 * _STD_VEL * h, np.full_like(h, 1e-5), 10 * _STD_VEL * h])
    cov = np.einsum("ni,ij->nij", std ** 2, np.eye(8))
    return mean, cov


def predict(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One step ahead for all tracks at once."""
    h = mean[:, 3]
    std = np.column_stack([_STD_POS * h, _STD_POS * h, np.full_like(h, 1e-2), _STD_POS * h,
                           _STD_VEL * h, _STD_VEL * h, np.full_like(h, 1e-5), _STD_VEL * h])
    q = np.einsum("ni,ij->nij", std ** 2, np.eye(8))
    mean = mean @ _F.T
    cov = _F @ cov @ _F.T + q
    return mean, cov


def project(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Measurement-space mean (N, 4) and covariance (N, 4, 4)."""
    h = mean[:, 3]
    std = np.column_stack([_STD_POS * h, _STD_POS * h, np.full_like(h, 1e-1), _STD_POS * h])
    r = np.einsum("ni,ij->nij", std ** 2, np.eye(4))
    return mean[:, :4], _H @ cov @ _H.T + r


def update(mean: np.ndarray, cov: np.ndarray, measurement: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Correct N tracks with their N matched xyah measurements."""
    z_mean, s = project(mean, cov)
    pht = cov @ _H.T  # (N, 8, 4)
    gain = np.linalg.solve(s, pht.transpose(0, 2, 1)).transpose(0, 2, 1)  # (N, 8, 4)
    innovation = measurement - z_mean
    mean = mean + np.einsum("nij,nj->ni", gain, innovation)
    cov = cov - gain @ s @ gain.transpose(0, 2, 1)
    return mean, cov


def gating_distance(mean: np.ndarray, cov: np.ndarray, measurements: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance (tracks x measurements) in xyah space."""
    z_mean, s = project(mean, cov)
    chol = np.linalg.cholesky(s)  # (T, 4, 4)
    d = measurements[None, :, :] - z_mean[:, None, :]  # (T, M, 4)
    sol = np.linalg.solve(chol[:, None], d[..., None])[..., 0]
    return (sol ** 2).sum(-1)


#: 95% quantile of chi-square with 4 degrees of freedom (DeepSORT's gate).
CHI2_95_4DOF = 9.4877
