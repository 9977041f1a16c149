"""Compiled (numba) loops for the ride metrics of the many designs of a sweep or a landscape.

With numpy each ISO 2631-1 quantity of a design is a pass of its own over the record (the weighting
filter, then the r.m.s., VDV, running r.m.s. for the MTVV, crest factor), each allocating a temporary array
the size of the run, and a causal IIR filter on one signal is bound by the latency of its multiply-add
chain. :func:`weighted_channels` filters the body accelerations of a whole chunk of designs side by side
(one design's dependency chain overlaps the others', and the loop over designs vectorises) with the
weighting's second-order sections exactly as ``scipy.signal.sosfilt`` does (direct form II transposed, the
same operations in the same order, started at rest), and accumulates every sum from the transient cut on
in the same pass; :func:`weighted_rows` filters the same way and keeps the filtered signals, for callers
that reduce them with numpy (bit for bit as one signal at a time); :func:`plain_channel` gives a signal's
minimum, maximum and squared deviation from a value in one pass. The filtered values are scipy's to the bit;
the sums of :func:`weighted_channels` run in another order than numpy's pairwise sums, so the figures of
:func:`lumped.evaluation.ride_metrics.ride_metrics_batch` agree with the plain reference
:func:`lumped.evaluation.ride_metrics.ride_metrics` to about 1e-14 relative (``tests/test_ride_metrics.py``
compares them). No FMA contraction, no reassociation: the same inputs give the same bits on a given
machine, whatever the other rows of a chunk.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def plain_channel(x, static):  # pragma: no cover - compiled
    """(min, max, sum of (x - ``static``)^2) of the 1-D signal ``x`` [any unit, e.g. N]; ``static``: the value
    the squared deviations are taken from [unit of ``x``]. The sum runs in four interleaved partial sums (a
    single running sum would wait for each add); a NaN in ``x`` makes it NaN."""
    n = x.shape[0]
    lo = x[0]
    hi = x[0]
    s0 = s1 = s2 = s3 = 0.0
    m = n - n % 4
    for i in range(0, m, 4):
        v0, v1, v2, v3 = x[i], x[i + 1], x[i + 2], x[i + 3]
        lo = min(lo, min(min(v0, v1), min(v2, v3)))
        hi = max(hi, max(max(v0, v1), max(v2, v3)))
        d0, d1, d2, d3 = v0 - static, v1 - static, v2 - static, v3 - static
        s0 += d0 * d0
        s1 += d1 * d1
        s2 += d2 * d2
        s3 += d3 * d3
    for i in range(m, n):
        v = x[i]
        lo = min(lo, v)
        hi = max(hi, v)
        d = v - static
        s0 += d * d
    return lo, hi, (s0 + s1) + (s2 + s3)


@njit(inline="always")
def _sos_sample(x, n, sos, z0, z1, y):  # pragma: no cover - compiled
    """Sample ``n`` of every row of ``x`` through the cascade ``sos`` into ``y`` (one value per row), the
    sections' states ``z0``, ``z1`` (n_sections, n_rows) advanced: scipy's ``sosfilt`` step (direct form II
    transposed), operation for operation, with the rows side by side so that the loop over them vectorises."""
    nsig = x.shape[0]
    for d in range(nsig):
        y[d] = x[d, n]
    for s in range(sos.shape[0]):
        b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
        for d in range(nsig):
            x_cur = y[d]
            x_new = b0 * x_cur + z0[s, d]
            z0[s, d] = b1 * x_cur - a1 * x_new + z1[s, d]
            z1[s, d] = b2 * x_cur - a2 * x_new
            y[d] = x_new


@njit(cache=True)
def weighted_rows(x, sos, out):  # pragma: no cover - compiled
    """Every row of ``x`` (n_signals, n_samples) through the cascade ``sos`` from rest into the same row of
    ``out``: ``scipy.signal.sosfilt(sos, x, axis=-1)`` to the bit, with the rows filtered side by side (a
    causal filter on one signal waits for its own multiply-add chain; the rows' chains overlap). Each row's
    output depends on that row alone.

    ``x``: the signals [any unit], one per row; ``sos``: (n_sections, 6) second-order sections (a0 = 1);
    ``out``: receives the filtered signals, the shape of ``x`` [unit of x].
    """
    nsig, nsamp = x.shape
    ns = sos.shape[0]
    z0 = np.zeros((ns, nsig))
    z1 = np.zeros((ns, nsig))
    y = np.empty(nsig)
    for n in range(nsamp):
        _sos_sample(x, n, sos, z0, z1, y)
        for d in range(nsig):
            out[d, n] = y[d]


@njit(cache=True)
def weighted_channels(x, sos, first, window, out):  # pragma: no cover - compiled
    """Weight every row of ``x`` (n_signals, n_samples) with the cascade ``sos`` from rest (scipy's
    ``sosfilt``, operation for operation) and, from sample ``first`` on, write per row into ``out``
    (n_signals, 4): the sum of y^2, the sum of y^4, max |y| and the largest sum of y^2 over ``window``
    consecutive samples (the first windows counted from ``first`` as if the signal were zero before it:
    ISO 2631-1 eq. 2's linear running r.m.s. of a record that starts at the cut). The y^2 sums are running
    sums in sample order, the cumulative sum of ``numpy.cumsum``. Each row's figures depend on that row alone.

    ``x``: the unweighted signals [any unit, e.g. m/s^2], one per row; ``sos``: (n_sections, 6) second-order
    sections of the weighting (a0 = 1); ``first``: index of the first evaluated sample; ``window``: running
    r.m.s. length [samples], >= 1; ``out``: receives the four figures per row [unit of x squared, to the
    fourth, unit of x, squared].
    """
    nsig, nsamp = x.shape
    ns = sos.shape[0]
    z0 = np.zeros((ns, nsig))
    z1 = np.zeros((ns, nsig))
    ring = np.zeros((window, nsig))
    y = np.empty(nsig)
    c = np.zeros(nsig)
    s4 = np.zeros(nsig)
    peak = np.zeros(nsig)
    best = np.zeros(nsig)
    for n in range(nsamp):
        _sos_sample(x, n, sos, z0, z1, y)
        if n < first:
            continue
        k = n - first
        j = k % window
        keep = 1.0 if k >= window else 0.0  # the window's start: the sum ``window`` samples back, or none yet
        for d in range(nsig):  # branch-free, so that it vectorises
            yd = y[d]
            q = yd * yd
            cd = c[d] + q
            c[d] = cd
            s4[d] += q * q
            a = abs(yd)
            peak[d] = a if a > peak[d] else peak[d]
            w = cd - keep * ring[j, d]
            ring[j, d] = cd
            best[d] = w if w > best[d] else best[d]
    for d in range(nsig):
        out[d, 0] = c[d]
        out[d, 1] = s4[d]
        out[d, 2] = peak[d]
        out[d, 3] = best[d]

