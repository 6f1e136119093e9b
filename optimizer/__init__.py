"""Inverse design: the constraint system of Eq. 5, Algorithms 1-3, baselines."""
