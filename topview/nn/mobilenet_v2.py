"""MobileNetV2 ``features`` trunk, laid out so the ImageNet state_dict (torchvision key names) loads as is.

Built here because torchvision cannot be installed beside the pinned torch.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

#: (expansion t, output channels c, repeats n, first stride s), from Sandler et al. 2018.
_CONFIG = [(1, 16, 1, 1), (6, 24, 2, 2), (6, 32, 3, 2), (6, 64, 4, 2), (6, 96, 3, 1), (6, 160, 3, 2), (6, 320, 1, 1)]
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _conv_bn_relu(inp: int, out: int, kernel: int, stride: int, groups: int = 1) -> list[nn.Module]:
    return [nn.Conv2d(inp, out, kernel, stride, kernel // 2, groups=groups, bias=False), nn.BatchNorm2d(out),
            nn.ReLU6(inplace=True)]


class InvertedResidual(nn.Module):
    def __init__(self, inp: int, out: int, stride: int, expand: int):
        super().__init__()
        hidden = inp * expand
        layers: list[nn.Module] = []
        if expand != 1:
            layers += _conv_bn_relu(inp, hidden, 1, 1)
        layers += _conv_bn_relu(hidden, hidden, 3, stride, groups=hidden)
        layers += [nn.Conv2d(hidden, out, 1, 1, 0, bias=False), nn.BatchNorm2d(out)]
        self.conv = nn.Sequential(*layers)
        self.use_residual = stride == 1 and inp == out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv(x) if self.use_residual else self.conv(x)


def mobilenet_v2_features(num_blocks: int = 19) -> nn.Sequential:
    """The trunk, optionally truncated to its first ``num_blocks`` of 19 (fewer blocks: cheaper, shallower)."""
    blocks: list[nn.Module] = [nn.Sequential(*_conv_bn_relu(3, 32, 3, 2))]
    channels = 32
    for t, c, n, s in _CONFIG:
        for i in range(n):
            blocks.append(InvertedResidual(channels, c, s if i == 0 else 1, t))
            channels = c
    blocks.append(nn.Sequential(*_conv_bn_relu(channels, 1280, 1, 1)))
    return nn.Sequential(*blocks[:num_blocks])


def output_channels(features: nn.Sequential) -> int:
    last = features[-1]
    convs = [m for m in last.modules() if isinstance(m, nn.Conv2d)]
    return convs[-1].out_channels


def load_imagenet_features(weights: Path | str, num_blocks: int = 19) -> nn.Sequential:
    """The trunk with ImageNet weights (``weights_only=True``: a plain state_dict, no pickled code)."""
    trunk = mobilenet_v2_features(num_blocks)
    state = torch.load(weights, map_location="cpu", weights_only=True)
    prefix = "features."
    state = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
    state = {k: v for k, v in state.items() if int(k.split(".")[0]) < num_blocks}
    missing, unexpected = trunk.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise ValueError(f"{weights}: not a MobileNetV2 features state_dict "
                         f"(missing {missing[:3]}..., unexpected {unexpected[:3]}...)")
    return trunk
