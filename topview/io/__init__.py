"""I/O at the edges: video, images, manifest, model files, MOT tables."""
