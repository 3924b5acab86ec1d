"""Synthetic CCTV scenes with exact ground truth: a seeded street, a pinhole camera, an H.264 clip."""

from topview.synth.clip import GeoPose, SynthClip, render_clip, synth
from topview.synth.scene import Scene, make_scene

__all__ = ["GeoPose", "Scene", "SynthClip", "make_scene", "render_clip", "synth"]
