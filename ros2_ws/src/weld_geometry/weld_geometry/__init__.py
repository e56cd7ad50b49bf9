"""Shared geometry of the weld stack: polylines, rotations and the arm model. Pure (numpy, PyYAML)."""
