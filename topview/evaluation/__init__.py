"""Accuracy against ground truth: detection AP and MOT metrics (via trackeval)."""
