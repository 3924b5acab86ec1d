"""2D boxes -> orientation (the paper's Algorithm 1) and 3D boxes on the ground plane."""
