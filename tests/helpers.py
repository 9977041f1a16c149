"""Small helpers shared by the model tests."""

import math

import numpy as np


def steady_sine_gain(r, name: str, f: float, t_from: float) -> complex:
    """Complex amplitude of signal ``name`` of response ``r`` at frequency ``f`` [Hz]: least squares on
    sin, cos and a constant over t >= ``t_from`` [s] (for input A sin(wt), gain = a + j b)."""
    keep = r.t >= t_from
    t, y = r.t[keep], r[name][keep]
    w = 2 * math.pi * f
    M = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(M, y, rcond=None)[0]
    return a + 1j * b
