"""Shared geometry of the weld stack: polylines, rotations, the arm model. Pure (numpy, PyYAML)."""
