"""Small helpers shared by the model tests."""

import numpy as np

from lumped.signals import fit_sine


def steady_sine_gain(r, name: str, f: float, t_from: float) -> complex:
    """Complex amplitude of signal ``name`` of response ``r`` at frequency ``f`` [Hz] over t >= ``t_from``
    [s] (for input A sin(wt), gain = a + j b; lumped.signals.fit_sine)."""
    keep = r.t >= t_from
    return fit_sine(r.t[keep], r[name][keep], f)


def assert_same_signals(a, b, rel: float, names=None):
    """Every signal of response ``a`` (or those in ``names``) equals that of reference ``b`` within ``rel``
    relative, and ``rel`` (1 + max |b|) absolute."""
    for name in names or a.names:
        np.testing.assert_allclose(a[name], b[name], rtol=rel, atol=rel * (1 + np.max(np.abs(b[name]))),
                                   err_msg=name)
