"""Small helpers shared by the model tests."""

from lumped.signals import fit_sine


def steady_sine_gain(r, name: str, f: float, t_from: float) -> complex:
    """Complex amplitude of signal ``name`` of response ``r`` at frequency ``f`` [Hz] over t >= ``t_from``
    [s] (for input A sin(wt), gain = a + j b; lumped.signals.fit_sine)."""
    keep = r.t >= t_from
    return fit_sine(r.t[keep], r[name][keep], f)
