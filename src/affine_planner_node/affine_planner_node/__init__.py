"""Affine planner: stress matrix, Lemmas 1-3, A(t), b(t) to the leaders (eq. 22)."""
