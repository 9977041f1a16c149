"""Inspection figures of an optimisation case (paper Fig. 7-34). The only module that imports matplotlib.

Uses matplotlib's object-oriented API (``matplotlib.figure.Figure``, no pyplot): no global figure state,
no GUI backend, safe to call from a command-line run or a notebook. The data come from
:mod:`lumped.study.inspection` in SI units; conversions for display (mm, kN, deg) happen here and every axis
label says its unit.

``case_figures(result, out_dir, landscape=None)`` writes, per case and per format (PNG and SVG):

* ``<case>_convergence``     -- objective, design-variable and term histories (Fig. 7-9, 15-20, 21-23,
                                25-27, 31-33);
* ``<case>_landscape``       -- objective over the two scale factors with the optimiser path (Fig. 24,
                                28); only when a landscape is given;
* ``<case>_characteristics`` -- initial vs optimised spring and damper curves (Fig. 21, 29, 30);
* ``<case>_time_histories``  -- initial vs optimised accelerations, tyre force, roll (Fig. 12-13, 34);
* ``<case>_bode``            -- Bode diagrams, initial vs optimised, analytic dashed (Fig. 10-11).

Each function ``*_figure(result, ...)`` returns a Figure so notebooks can show or restyle it.
"""

from __future__ import annotations

import functools
import gc
import hashlib
import inspect
import io
import math
import struct
import textwrap
import types
import zlib
from contextlib import contextmanager
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib import font_manager, ft2font
from matplotlib import transforms as mtransforms
from matplotlib.axis import Axis
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.collections import LineCollection
from matplotlib.colors import BoundaryNorm
from matplotlib.figure import Figure
from matplotlib.ft2font import RenderMode
from matplotlib.lines import Line2D
from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullFormatter, NullLocator

from lumped.study import inspection
from pipeline.numbers import fmt
from pipeline.outputs import atomic_path, file_stem
from pipeline.palette import hex_colour, set_colours

COLOURS = {"initial": "#1f77b4", "optimum": "#d62728", "base": "0.45"}
NAMES = {"initial": "initial", "optimum": "optimised", "base": "base shape (scale 1)"}
VARIABLE_COLOURS = ("#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
VARIABLE_LABELS = {
    "spring": "spring scale factor",
    "damper": "damper scale factor",
    "spring_compression": "spring scale factor (compression)",
    "spring_extension": "spring scale factor (extension)",
    "damper_compression": "damper scale factor (compression)",
    "damper_extension": "damper scale factor (extension)",
}
DPI = 150
# dense time histories are rasterised inside the SVG (axes and text stay vector): a 40 s run at 1 kHz
# would otherwise be megabytes of path data per line
_RASTER_POINTS = 5000
_BANDS = 24.0  # band averaging of nonlinear Bode estimates, bands per octave

# display units: SI name -> (factor, label)
_DISPLAY = {"m/s^2": (1.0, "m/s²"), "N": (1e-3, "kN"), "rad": (180.0 / math.pi, "deg"), "m": (1e3, "mm"),
            "-": (1.0, "-"), "m/s": (1.0, "m/s")}


def _display(unit: str) -> tuple[float, str]:
    return _DISPLAY.get(unit, (1.0, unit))


def _title(result, kind: str, what: str) -> str:
    case = result.case
    ref = inspection.paper_figure(case.name, kind)
    where = f"paper {ref}" if ref else "no counterpart in the paper"
    return f"{case.name}: {what}  ({where})\n{case.title}"


def _grid(ax):
    ax.grid(True, which="major", color="0.85", linewidth=0.6)
    ax.grid(True, which="minor", color="0.93", linewidth=0.4)
    ax.set_axisbelow(True)


def _wrap(text: str, width: float, fontsize: float) -> str:
    """``text`` broken into lines no wider than ``width`` [in] at ``fontsize`` [pt] (about 0.56 em a
    character of DejaVu Sans): the figures are written at their own size, so a title wider than its
    column would be cut off at the canvas edge."""
    n = max(20, int(width * 72.0 / (0.56 * fontsize)))
    return "\n".join(textwrap.fill(line, n) for line in text.split("\n"))


def _scale_text(pair) -> str:
    c, e = pair
    return f"{c:.3f}" if c == e else f"{c:.3f} / {e:.3f} (compr. / ext.)"


# ------------------------------------------------------------------------------------------------------
# Convergence

def convergence_figure(result, data: dict | None = None) -> Figure:
    """Objective, design-variable and term histories over the iterations (3 panels; the third stacks one
    axis per term so each keeps its unit).

    ``result``: the case result; ``data``: its :func:`lumped.study.inspection.convergence` (computed when None).
    """
    d = data or inspection.convergence(result)
    terms = d["terms"]
    fig = Figure(figsize=(15.0, 5.2), layout="constrained")
    gs = fig.add_gridspec(1, 3)
    column = 15.0 / 3 - 0.2  # a column's width [in], over which its titles may run
    k = d["k"]
    n_it = len(k) - 1

    ax = fig.add_subplot(gs[0, 0])
    ax.plot(k, d["value"], "o-", color="k", markersize=3.5, linewidth=1.2)
    origin = _winning_origin(result)
    ax.plot(k[0], d["value"][0], "o", color=COLOURS["initial"], markersize=8,
            label=f"{'start' if origin == 'start' else 'best global-stage point'}  I = {d['value'][0]:.4f}")
    ax.plot(k[-1], d["value"][-1], "*", color=COLOURS["optimum"], markersize=13,
            label=f"optimum  I = {d['value'][-1]:.4f}")
    ax.set_xlabel("iteration [-]")
    norm = "sum of weighted terms / start values" if result.case.normalise else "sum of weighted terms"
    ax.set_ylabel(f"objective I [-]  ({norm})")
    status = "converged" if d["success"] else "NOT converged"
    runs = len(result.optimisation.runs)
    ax.set_title(_wrap(f"(a) objective: {d['method']} from the {origin} point (best of {runs} local run"
                       f"{'s' if runs != 1 else ''}), {n_it} iterations, {d['n_evaluations'][-1]} runs, {status}",
                       column, 9), fontsize=9)
    ax.legend(fontsize=8)
    _grid(ax)

    ax = fig.add_subplot(gs[0, 1], sharex=ax)
    x = d["x"]
    drawn = set()
    for j, name in enumerate(d["variables"]):
        col = VARIABLE_COLOURS[j % len(VARIABLE_COLOURS)]
        ax.plot(k, x[:, j], "o-", color=col, markersize=3.5, linewidth=1.2,
                label=f"{VARIABLE_LABELS.get(name, name)}: {x[0, j]:.3f} → {x[-1, j]:.3f}")
        for bound, word in ((d["lower"][j], "lower"), (d["upper"][j], "upper")):
            # a bound is drawn only when a variable comes near it (otherwise it would squash the scale),
            # and once per value
            near = np.min(np.abs(x[:, j] - bound)) < 0.05 * (d["upper"][j] - d["lower"][j])
            if near and (word, bound) not in drawn:
                drawn.add((word, bound))
                ax.axhline(bound, color="0.4", linestyle=":", linewidth=1.0)
                ax.annotate(f"{word} bound {bound:g}", (k[-1], bound), fontsize=7, color="0.3", ha="right",
                            va="bottom" if word == "lower" else "top")
    ax.set_xlabel("iteration [-]")
    ax.set_ylabel("scale factor C (eq. 25) [-]")
    bounds = ", ".join(f"[{lo:g}, {hi:g}]" for lo, hi in zip(d["lower"], d["upper"]))
    ax.set_title(_wrap(f"(b) design variables (bounds {bounds})", column, 9), fontsize=9)
    ax.legend(fontsize=8)
    _grid(ax)

    sub = gs[0, 2].subgridspec(len(terms), 1)
    first = None
    for i, (name, t) in enumerate(terms.items()):
        ax = fig.add_subplot(sub[i, 0], sharex=first or ax)
        first = first or ax
        if "ratio" in t:
            base = "a_w" if name == "comfort_loss" else "ΔF_tyre"
            ax.plot(k, t["ratio"], "o-", color="k", markersize=3, linewidth=1.0)
            limit = 1.0 + t["allowance"]
            ax.axhline(limit, color=COLOURS["optimum"], linestyle="--", linewidth=1.0,
                       label=f"allowance {limit:g}: term = max(0, ratio − {limit:g})")
            ax.set_ylabel(f"{base} / {base},prev [-]", fontsize=8)
            ax.legend(fontsize=7, loc="best")
            label = f"{t['label']} (w = {t['weight']:g}): {base} relative to the previous optimum"
        else:
            f, unit = _display(t["unit"])
            v = t["values"] * f
            ax.plot(k, v, "o-", color="k", markersize=3, linewidth=1.0)
            ax.set_ylabel(f"[{unit}]", fontsize=8)
            change = t["values"][-1] / t["values"][0] - 1.0 if t["values"][0] != 0 else math.nan
            label = (f"{t['label']} (w = {t['weight']:g}): {v[0]:.4g} → {v[-1]:.4g} {unit} "
                     f"({100 * change:+.1f} %)")
        ax.set_title(("(c) objective terms\n" if i == 0 else "") + _wrap(label, column - 1.2, 8), fontsize=8)
        ax.tick_params(labelsize=8)
        if i < len(terms) - 1:
            ax.tick_params(labelbottom=False)
        else:
            ax.set_xlabel("iteration [-]")
        _grid(ax)
    for ax in fig.axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(_title(result, "convergence", "optimisation history"), fontsize=11)
    return fig


# ------------------------------------------------------------------------------------------------------
# Landscape

def _winning_origin(result) -> str:
    o = result.optimisation
    return next((r.origin for r in o.runs if tuple(r.x) == tuple(o.x)), "start")


def landscape_figure(result, land, data: dict | None = None) -> Figure:
    """Filled contour of the objective over the two scale factors, with the optimiser's path (every
    recorded iteration), the start, the optimum, the grid minimum and every evaluated design.

    ``result``: the case result; ``land``: its landscape; ``data``: its
    :func:`lumped.study.inspection.convergence` (computed when None).
    """
    d = data or inspection.convergence(result)
    fig = Figure(figsize=(8.4, 7.0), layout="constrained")
    ax = fig.add_subplot()
    v = np.asarray(land.value, dtype=float)
    finite = v[np.isfinite(v)]
    if finite.size == 0:
        raise ValueError("the landscape has no finite value (every grid run failed)")
    # levels at quantiles of the grid values: the objective often spans an order of magnitude (soft
    # damping, stop contact) while the optimum sits in a shallow basin; equal-count bands show both
    levels = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, 26)))
    if levels.size < 2:
        levels = np.array([finite[0] - 0.5, finite[0] + 0.5])
    cs = ax.contourf(land.x, land.y, v, levels=levels, cmap="viridis",
                     norm=BoundaryNorm(levels, ncolors=256))
    ax.contour(land.x, land.y, v, levels=levels[1:-1:2], colors="w", linewidths=0.4, alpha=0.7)
    cb = fig.colorbar(cs, ax=ax, shrink=0.9, spacing="uniform", format="%.4g")
    cb.set_ticks(levels[::2])
    cb.ax.tick_params(labelsize=8)
    cb.set_label("objective I [-]  (bands hold equal numbers of grid points)")
    ev = d["evaluations"]
    ax.plot(ev[:, 0], ev[:, 1], "+", color="#ff7f0e", markersize=6, markeredgewidth=1.0,
            label=f"designs evaluated by the local runs ({len(ev)}, incl. gradient steps)")
    x = d["x"]
    others = [r for r in result.optimisation.runs if tuple(r.iterations[0].x) != tuple(x[0])] if x.size else []
    for j, r in enumerate(others):
        p = np.array([it.x for it in r.iterations], dtype=float)
        ax.plot(p[:, 0], p[:, 1], "-", color="0.85", linewidth=1.0, clip_on=False)
        ax.plot(p[-1, 0], p[-1, 1], "D", color="0.85", markeredgecolor="k", markersize=6, clip_on=False,
                label=(f"other local runs ({len(others)}): paths and ends" if j == 0 else None))
    ax.plot(x[:, 0], x[:, 1], "-o", color="w", markeredgecolor="k", markersize=4.5, linewidth=1.4,
            label=f"returned run's path ({len(x) - 1} iterations, from the "
                  f"{_winning_origin(result)} point)")
    s0 = np.asarray(result.start, dtype=float)
    i0 = result.objective.combine(result.start_terms) if result.objective is not None else d["value"][0]
    ax.plot(s0[0], s0[1], "o", color=COLOURS["initial"], markeredgecolor="w", markersize=11,
            label=f"start ({s0[0]:.3f}, {s0[1]:.3f}), I = {i0:.4f}")
    ax.plot(x[-1, 0], x[-1, 1], "*", color=COLOURS["optimum"], markeredgecolor="w", markersize=18,
            label=f"optimum ({x[-1, 0]:.3f}, {x[-1, 1]:.3f}), I = {d['value'][-1]:.4f}")
    iy, ix = np.unravel_index(np.nanargmin(v), v.shape)
    ax.plot(land.x[ix], land.y[iy], "X", color="k", markeredgecolor="w", markersize=10,
            label=f"grid minimum ({land.x[ix]:.3f}, {land.y[iy]:.3f}), I = {v[iy, ix]:.4f}")
    ax.set_xlabel(f"{VARIABLE_LABELS.get(land.variables[0], land.variables[0])} [-]")
    ax.set_ylabel(f"{VARIABLE_LABELS.get(land.variables[1], land.variables[1])} [-]")
    ax.set_xlim(land.x[0], land.x[-1])
    ax.set_ylim(land.y[0], land.y[-1])
    ax.set_aspect("equal" if math.isclose(np.ptp(land.x), np.ptp(land.y), rel_tol=0.5) else "auto")
    ax.legend(fontsize=8, loc="upper right", framealpha=0.85)
    notes = [f"{land.x.size} × {land.y.size} grid, {land.wall_time:.1f} s"]
    if land.failed:
        notes.append(f"{land.failed} runs failed (blank)")
    if len(result.case.design) > 2:
        notes.append("slice: other variables held at "
                     f"({', '.join(f'{v:.3g}' for v in land.centre[2:])}); paths projected")
    ax.set_title("objective landscape: " + "; ".join(notes), fontsize=9)
    fig.suptitle(_title(result, "landscape", "objective landscape and optimiser path"), fontsize=11)
    return fig


# ------------------------------------------------------------------------------------------------------
# Characteristic curves

def characteristics_figure(result, data: dict | None = None) -> Figure:
    """Spring force vs suspension travel and damper force vs velocity, initial vs optimised.

    ``result``: the case result; ``data``: its :func:`lumped.study.inspection.characteristic_curves` (computed
    when None).
    """
    d = data or inspection.characteristic_curves(result)
    sp, dp = d["spring"], d["damper"]
    fig = Figure(figsize=(13.0, 5.4), layout="constrained")
    ax_s, ax_d = fig.subplots(1, 2)
    show_base = d["scales"]["initial"] != {"spring": (1.0, 1.0), "damper": (1.0, 1.0)}
    keys = (("base",) if show_base else ()) + ("initial", "optimum")
    s_mm = sp["travel"] * 1e3
    bump, rebound = sp["bump_clearance"] * 1e3, sp["rebound_clearance"] * 1e3
    ax_s.axvspan(bump, s_mm[-1], color="0.92", zorder=0)
    ax_s.axvspan(s_mm[0], -rebound, color="0.92", zorder=0)
    for x_text, text in ((0.5 * (bump + s_mm[-1]), "bump stop contact"),
                         (0.5 * (s_mm[0] - rebound), "rebound stop contact")):
        ax_s.text(x_text, 0.97, text, transform=ax_s.get_xaxis_transform(), fontsize=7, color="0.35",
                  ha="center", va="top", rotation=90)
    outside = (s_mm > bump) | (s_mm < -rebound)
    for key in keys:
        style = dict(color=COLOURS[key], linewidth=1.0 if key == "base" else 1.8,
                     linestyle=":" if key == "base" else "-")
        scale = "" if key == "base" else f", C = {_scale_text(d['scales'][key]['spring'])}"
        ax_s.plot(s_mm, sp["force"][key] * 1e-3, label=f"{NAMES[key]}{scale}", **style)
        if key != "base":
            el = np.where(outside, sp["elastic"][key], np.nan) * 1e-3
            ax_s.plot(s_mm, el, color=COLOURS[key], linewidth=1.0, linestyle="--")
            s0, f0 = sp["static"][key]
            ax_s.plot(s0 * 1e3, f0 * 1e-3, "o", color=COLOURS[key], markersize=7, markeredgecolor="k",
                      label=f"{NAMES[key]} static position: {round(s0 * 1e3, 1) + 0.0:+.1f} mm")
    ax_s.plot([], [], color="0.3", linestyle="--", linewidth=1.0, label="spring + stop (dashed)")
    ax_s.axhline(sp["static_load"] * 1e-3, color="0.3", linestyle=":", linewidth=0.9)
    ax_s.annotate(f" static load {sp['static_load'] * 1e-3:.2f} kN", (-rebound, sp["static_load"] * 1e-3),
                  fontsize=7, va="bottom", color="0.3")
    ax_s.set_xlim(s_mm[0], s_mm[-1])
    ax_s.set_xlabel("suspension travel from design ride height [mm] (bump +)")
    ax_s.set_ylabel(f"spring force per {sp['per']} [kN] (compression +)")
    ax_s.set_title(f"spring ({d['variants']['spring']})", fontsize=10)
    ax_s.legend(fontsize=8, loc="lower right")
    _grid(ax_s)

    v = dp["velocity"]
    if dp["fitted_range"] is not None:
        vmin, vmax = dp["fitted_range"]
        if v[-1] > vmax:
            ax_d.axvspan(vmax, v[-1], color="0.92", zorder=0)
        if v[0] < vmin:
            ax_d.axvspan(v[0], vmin, color="0.92", zorder=0)
        if v[-1] > vmax or v[0] < vmin:
            ax_d.text(0.99, 0.02, "grey: beyond the curve data, linear extrapolation", fontsize=7,
                      color="0.35", ha="right", transform=ax_d.transAxes)
    for key in keys:
        style = dict(color=COLOURS[key], linewidth=1.0 if key == "base" else 1.8,
                     linestyle=":" if key == "base" else "-")
        scale = "" if key == "base" else f", C = {_scale_text(d['scales'][key]['damper'])}"
        ax_d.plot(v, dp["force"][key] * 1e-3, label=f"{NAMES[key]}{scale}", **style)
    ax_d.axhline(0.0, color="0.5", linewidth=0.6)
    ax_d.axvline(0.0, color="0.5", linewidth=0.6)
    ax_d.set_xlim(v[0], v[-1])
    ax_d.set_xlabel("damper velocity [m/s] (compression +, extension −)")
    ax_d.set_ylabel(f"damper force per {sp['per']} [kN] (compression +)")
    ax_d.set_title(f"damper ({d['variants']['damper']})", fontsize=10)
    ax_d.legend(fontsize=8, loc="upper left")
    _grid(ax_d)
    fig.suptitle(_title(result, "characteristics", "initial and optimised characteristics"), fontsize=11)
    return fig


# ------------------------------------------------------------------------------------------------------
# Time histories

def _frequency_axis(ax, t: np.ndarray, f: np.ndarray):
    """Top axis with the chirp's instantaneous frequency [Hz] at the times it is reached."""
    top = ax.twiny()
    top.set_xlim(ax.get_xlim())
    nice = np.array([0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0])
    rising = np.concatenate([[True], np.diff(f) > 0])
    tt, ff = t[rising], f[rising]
    nice = nice[(nice >= ff[0]) & (nice <= ff[-1])]
    top.xaxis.set_major_locator(FixedLocator(np.interp(nice, ff, tt)))
    top.set_xticklabels([f"{v:g}" for v in nice], fontsize=8)
    top.xaxis.set_minor_formatter(NullFormatter())
    top.set_xlabel("instantaneous road frequency [Hz]", fontsize=8)


def time_histories_figure(result, data: dict | None = None) -> Figure:
    """Initial vs optimised body and wheel acceleration, tyre force and (half car) roll on the case's
    road; the transient that the objective ignores is shaded.

    ``result``: the case result; ``data``: its :func:`lumped.study.inspection.time_histories` (computed when
    None).
    """
    d = data or inspection.time_histories(result)
    sig = d["signals"]
    fig = Figure(figsize=(13.0, 2.55 * len(sig) + 1.3), layout="constrained")
    axes = fig.subplots(len(sig), 1, sharex=True, squeeze=False)[:, 0]
    t = d["t"]
    raster = t.size > _RASTER_POINTS
    for ax, s in zip(axes, sig):
        f, unit = _display(s["unit"])
        # the larger response behind, so that both envelopes stay visible; the legend keeps its order
        order = sorted(("initial", "optimum"), key=lambda key: -s["rms"][key])
        lines = {}
        for z, key in enumerate(order):
            (lines[key],) = ax.plot(t, s[key] * f, color=COLOURS[key], linewidth=0.6, alpha=0.85, zorder=2 + z,
                                    rasterized=raster,
                                    label=f"{NAMES[key]}: r.m.s. {s['rms'][key] * f:.4g} {unit}")
        ax.axvspan(t[0], t[0] + d["t_cut"], color="0.88", zorder=0)
        if s.get("limits") is not None:
            lo_stop, hi_stop = (v * f for v in s["limits"])
            ax.axhline(hi_stop, color="k", linestyle="--", linewidth=0.9)
            ax.annotate("bump stop", (t[-1], hi_stop), fontsize=7, ha="right", va="bottom")
            # the rebound stop only when the travel comes within a third of the way to it
            vals = np.concatenate([s["initial"], s["optimum"]]) * f
            if vals.min() < lo_stop / 3.0:
                ax.axhline(lo_stop, color="k", linestyle="--", linewidth=0.9)
                ax.annotate("rebound stop", (t[-1], lo_stop), fontsize=7, ha="right", va="bottom")
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.3 * (hi - lo))  # headroom for the legend
        ax.set_ylabel(f"{s['label']}\n[{unit}]", fontsize=9)
        ax.legend(handles=[lines["initial"], lines["optimum"]], fontsize=8, loc="upper right", ncols=2,
                  framealpha=0.85)
        _grid(ax)
    # anchored at the band's left edge, not centred on it: a short cut (2 s of a 40 s chirp) is narrower than
    # the label, which then ran over the axes' left edge
    axes[0].annotate("transient\n(not evaluated)", (t[0], 0.97), xycoords=axes[0].get_xaxis_transform(),
                     xytext=(3, 0), textcoords="offset points", fontsize=7, ha="left", va="top", color="0.35")
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(t[0], t[-1])
    if d["road_frequency"] is not None:
        _frequency_axis(axes[0], t, d["road_frequency"])
    fig.suptitle(_title(result, "time_histories", f"responses on the case's road ({d['road']}); "
                                                  "unweighted r.m.s. after the cut, about the mean"), fontsize=11)
    return fig


# ------------------------------------------------------------------------------------------------------
# Bode diagrams

def _db(h: np.ndarray) -> np.ndarray:
    return 20.0 * np.log10(np.abs(h))


def _phase_deg(h: np.ndarray) -> np.ndarray:
    """Unwrapped phase [deg], starting in (-180, 180] at the lowest frequency."""
    return np.degrees(np.unwrap(np.angle(h)))


def _frequency_ticks(ax, f_min: float, f_max: float):
    """Plain-number ticks (0.1, 0.2, 0.5, 1, 2, 5, ...) on a logarithmic frequency axis."""
    ticks = [m * 10.0 ** e for e in range(-2, 4) for m in (1.0, 2.0, 5.0)]
    ax.xaxis.set_major_locator(FixedLocator([t for t in ticks if f_min * 0.999 <= t <= f_max * 1.001]))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlim(f_min, f_max)


def bode_figure(result, data: dict | None = None) -> Figure:
    """Magnitude and phase of the initial and optimised designs: chirp estimate solid, analytic (linear
    designs) dashed. One column per response (body, wheel/axle, half car: roll).

    ``result``: the case result; ``data``: its :func:`lumped.study.inspection.frequency_responses` (computed
    when None).
    """
    d = data or inspection.frequency_responses(result, bands_per_octave=_BANDS)
    ch = d["channels"]
    fig = Figure(figsize=(5.0 * len(ch) + 1.0, 7.6), layout="constrained")
    axes = fig.subplots(2, len(ch), sharex=True, squeeze=False)
    f = d["f"]
    for j, c in enumerate(ch):
        am, ap = axes[0, j], axes[1, j]
        for key in ("initial", "optimum"):
            h = d["estimate"][key][c["name"]]
            col = COLOURS[key]
            if d["analytic"][key] is not None:
                am.semilogx(f, _db(h), color=col, linewidth=2.2, alpha=0.55, label=f"{NAMES[key]}, simulated (chirp)")
                ap.semilogx(f, _phase_deg(h), color=col, linewidth=2.2, alpha=0.55)
                ha = d["analytic"][key][c["name"]]
                err = d["max_relative_error"][key][c["name"]]
                am.semilogx(f, _db(ha), color=col, linewidth=1.0, linestyle="--",
                            label=f"{NAMES[key]}, analytic (max. difference {100 * err:.2g} %)")
                ap.semilogx(f, _phase_deg(ha), color=col, linewidth=1.0, linestyle="--")
            else:
                # nonlinear: raw bins faint (their ripple is odd-order distortion), band average on top
                fb, hb = d["smoothed"]["f"][key], d["smoothed"][key][c["name"]]
                am.semilogx(f, _db(h), color=col, linewidth=0.6, alpha=0.3)
                ap.semilogx(f, _phase_deg(h), color=col, linewidth=0.6, alpha=0.3)
                am.semilogx(fb, _db(hb), color=col, linewidth=1.8,
                            label=f"{NAMES[key]}, simulated (chirp, nonlinear; faint: FFT bins)")
                ap.semilogx(fb, _phase_deg(hb), color=col, linewidth=1.8)
        am.set_title(c["label"], fontsize=10)
        am.set_ylabel(f"magnitude [dB]  (20 log10 |H|, H in {c['unit']})", fontsize=9)
        ap.set_ylabel("phase [deg]")
        ap.set_xlabel("frequency [Hz]")
        # every 45 deg, the ticks within the view only: a tick outside it is still made and updated
        lo, hi = ap.get_ylim()
        phase = np.arange(-720, 721, 45)
        ap.yaxis.set_major_locator(FixedLocator(phase[(phase >= lo - 45) & (phase <= hi + 45)]))
        am.legend(fontsize=7, loc="lower left")
        for ax in (am, ap):
            _grid(ax)
            _frequency_ticks(ax, f[0], f[-1])
    r = d["road"]
    notes = [f"chirp {1e3 * r['amplitude']:g} mm ({r['amplitude_law']} law), {r['sweep']} sweep "
             f"{r['f_start']:.3g}-{r['f_end']:.3g} Hz over {r['duration']:.3g} s at {r['speed']:g} m/s, "
             f"{r['runout']:g} s run-out; H = odd part of Y(f) / U(f) over the complete record"]
    if not all(d["linear"].values()):
        notes.append(f"nonlinear: best linear approximation at this amplitude, 1/{_BANDS:g}-octave band average")
    for key, events in d["regime_events"].items():
        if events:
            notes.append(f"{NAMES[key]}: {', '.join(events)}")
    # inside the canvas, where the constrained layout makes room for it
    fig.supxlabel(_wrap("; ".join(notes), fig.get_figwidth() - 0.4, 8), fontsize=8, color="0.25")
    fig.suptitle(_title(result, "bode", "Bode diagrams, initial vs optimised"), fontsize=11)
    return fig


# ------------------------------------------------------------------------------------------------------
# All figures of a case

def _save(fig: Figure, stem: Path, formats) -> list[Path]:
    """Write ``fig`` as ``stem.<format>`` for each of ``formats``; returns the paths.

    The layout engine (constrained layout) runs once and is then switched off, and each format is drawn
    once: ``savefig``'s own path would lay the figure out and draw it up to three times (a layout pass, a
    tight bounding box, the drawing). The figures keep everything inside their canvas (the Bode note is a
    ``supxlabel``), so no tight box is needed; ``tests/test_inspection.py`` checks that no text is clipped.
    The log axes' minor ticks become two artists each (:func:`_light_minor_ticks`), each axis computes its
    ticks and their label boxes once per state (:func:`_ticks_once`), the cyclic garbage collector waits
    (:func:`_gc_paused`), and the PNG is written by :func:`_write_png`.

    ``fig``: the figure (laid out and modified in place); ``stem``: the path without suffix; ``formats``:
    file formats ("png", "svg", or any other that matplotlib writes).
    """
    with _gc_paused():
        fig.set_dpi(DPI)
        canvas = _Canvas(fig)
        minor_ticks = _light_minor_ticks(fig)
        restore = _ticks_once(fig)
        try:
            engine = fig.get_layout_engine()
            if engine is not None:
                with _fonts_in_memory():
                    engine.execute(fig)
                fig.set_layout_engine("none")
            minor_ticks()
            paths = []
            for kind in formats:
                path = stem.with_suffix(f".{kind}")
                with atomic_path(path) as tmp:
                    if kind == "png":
                        with _fonts_in_memory():
                            _write_png(fig, canvas, tmp)
                    else:
                        fig.savefig(tmp, format=kind, dpi=DPI)
                paths.append(path)
        finally:
            restore()
    return paths


@contextmanager
def _gc_paused():
    """Hold Python's cyclic garbage collector while a figure is built and drawn. A figure makes tens of
    thousands of small objects that live until it is written; each automatic collection on the way walks
    them all again (3-5 % of a figure's CPU time, more in a worker whose heap holds the simulation
    libraries). The figure's garbage goes at the first collection after it."""
    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def _source_digest(fn) -> str | None:
    """A digest of the source of the function ``fn`` (None: no source, or no function)."""
    try:
        return hashlib.sha256(inspect.getsource(fn).encode()).hexdigest()[:16]
    except (OSError, TypeError):
        return None


# the digest of matplotlib 3.11's RendererAgg._draw_text_glyphs_and_boxes, which _Renderer's follows: with
# any other version of it, matplotlib's own is used
_GLYPH_LOOP = "ccc4749c98095394"
_GLYPHS: dict = {}  # (font, size, dpi, glyph, transform, position in the pixel, flags, mode) -> its bitmap
_GLYPHS_KEPT = 100_000  # bitmaps kept (a few hundred bytes each); the case figures of a job draw about 8,000


class _Renderer(RendererAgg):
    """matplotlib's Agg renderer, which also answers a font's line metrics (ascent, descent and line gap
    [px] from its OS/2 or hhea table) once per font and size instead of for every text extent: matplotlib
    3.11 asks for them each time a text is laid out, reading the tables anew (a Python dict built from the
    font file per table and call); the values are those matplotlib computes itself (the same expression).
    Older matplotlib versions do not ask."""

    def __init__(self, width, height, dpi):
        super().__init__(width, height, dpi)
        self._line_metrics = {}

    def _get_font_height_metrics(self, prop):
        """(ascent, descent, line gap) [px] of the font ``prop`` at this renderer's dpi, as
        ``matplotlib.text.Text._get_layout`` computes them (None, None, None: no such table)."""
        known = self._line_metrics.get(prop)
        if known is None:
            known = (None, None, None)
            font = font_manager.get_font(font_manager.fontManager._find_fonts_by_props(prop))
            for table_name, gap, ascent, descent in (("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
                                                     ("hhea", "lineGap", "ascent", "descent")):
                table = font.get_sfnt_table(table_name)
                if table is None:
                    continue
                # the order of matplotlib's own expression, for the same bits
                scale = 1 / font.get_sfnt_table("head")["unitsPerEm"] * prop.get_size_in_points() * self.dpi / 72
                known = (table[ascent] * scale, -table[descent] * scale, table[gap] * scale)
                break
            self._line_metrics[prop.copy()] = known  # a copy: FontProperties is mutable
        return known

    if _source_digest(getattr(RendererAgg, "_draw_text_glyphs_and_boxes", None)) == _GLYPH_LOOP:
        def _draw_text_glyphs_and_boxes(self, gc, x, y, angle, glyphs, boxes):
            """Draw the glyphs of a text as matplotlib 3.11's renderer does, each rendered by FreeType once
            per process for each font, size, glyph, transform and position within its pixel
            (:data:`_GLYPHS`), then the boxes (mathtext rules) by matplotlib's own code.

            FreeType renders a glyph at the text's position given in 1/64 px; moved by whole pixels the
            outline, and so the bitmap, moves by whole pixels, and the bitmap is the same. Two thirds of
            the glyphs the case figures draw are such repeats (digits, letters of the labels); each
            FreeType render loads and hints the glyph anew. Each font is left with the size and
            transform matplotlib's loop leaves it with. ``tests/test_inspection.py`` compares the pixels
            with matplotlib's own drawing.

            ``gc``: the graphics context; ``x``, ``y``: the text's position [px] (y downwards); ``angle``:
            its angle [deg]; ``glyphs``: (font, size [pt], glyph index, slant, extend, dx, dy [px]) each;
            ``boxes``: (dx, dy, width, height) [px] each.
            """
            cos = math.cos(math.radians(angle))
            sin = math.sin(math.radians(angle))
            load_flags = get_hinting_flag()
            mode = RenderMode.NORMAL if gc.get_antialiased() else RenderMode.MONO
            height, dpi, draw, cache = self.height, self.dpi, self._renderer.draw_text_image, _GLYPHS
            if len(cache) > _GLYPHS_KEPT:
                cache.clear()
            matrices: dict = {}
            applied: dict = {}  # font -> (size, matrix, position) set on it here
            wanted: dict = {}  # font -> the same, as matplotlib's loop would leave it
            for font, size, glyph_index, slant, extend, dx, dy in glyphs:  # dy is upwards
                known = matrices.get((slant, extend))
                if known is None:
                    m = (0x10000 * np.array([[cos, -sin], [sin, cos]])
                         @ [[extend, extend * slant], [0, 1]]).round().astype(int)
                    known = matrices[(slant, extend)] = (m, tuple(m.ravel().tolist()))
                matrix, matrix_key = known
                # FreeType's y is upwards
                px, py = round(0x40 * (x + dx * cos - dy * sin)), round(0x40 * (height - y + dx * sin + dy * cos))
                wanted[font] = state = (size, matrix, px, py)
                key = (font, size, dpi, glyph_index, matrix_key, px & 63, py & 63, load_flags, mode)
                bitmap = cache.get(key)
                if bitmap is None:
                    font.set_size(size, dpi)
                    font._set_transform(matrix, [px, py])
                    applied[font] = state
                    rendered = font._render_glyph(glyph_index, load_flags, mode)
                    buffer = rendered.buffer
                    if mode is not RenderMode.NORMAL:
                        buffer *= 0xff
                    # the place relative to the whole pixel the glyph starts in
                    bitmap = cache[key] = (buffer, rendered.left - (px >> 6), rendered.top - (py >> 6))
                buffer, left, top = bitmap
                # draw_text_image's y is downwards & the bitmap bottom side
                draw(buffer, left + (px >> 6), int(height) - (top + (py >> 6)) + buffer.shape[0], 0, gc)
            for font, state in wanted.items():
                if applied.get(font) is not state:
                    size, matrix, px, py = state
                    font.set_size(size, dpi)
                    font._set_transform(matrix, [px, py])
            super()._draw_text_glyphs_and_boxes(gc, x, y, angle, (), boxes)


class _Canvas(FigureCanvasAgg):
    """The Agg canvas, drawing with :class:`_Renderer`."""

    def get_renderer(self):
        """The canvas' renderer, made again when the figure's size or dpi changed (as matplotlib's own)."""
        w, h = self.get_width_height(physical=True)
        key = w, h, self.figure.dpi
        if self._lastKey != key:
            self.renderer = _Renderer(w, h, self.figure.dpi)
            self._lastKey = key
        return self.renderer


class _FontsFromMemory(types.ModuleType):
    """Stands for :mod:`matplotlib.ft2font` inside :mod:`matplotlib.font_manager` while
    :func:`_fonts_in_memory` holds: the same module, except that a font is opened on the file's bytes in
    memory instead of the file."""

    _bytes: dict[str, bytes] = {}

    def __getattr__(self, name):
        return getattr(ft2font, name)

    @staticmethod
    def FT2Font(path, *args, **kwargs):  # noqa: N802  (matplotlib's name)
        """An ``FT2Font`` of the font file ``path`` read into memory (``args``, ``kwargs``: FT2Font's)."""
        if isinstance(path, (str, bytes)) or hasattr(path, "__fspath__"):
            key = str(path)
            if key not in _FontsFromMemory._bytes:
                with open(path, "rb") as fh:
                    _FontsFromMemory._bytes[key] = fh.read()
            path = io.BytesIO(_FontsFromMemory._bytes[key])
        return ft2font.FT2Font(path, *args, **kwargs)


_FROM_MEMORY = _FontsFromMemory("ft2font_from_memory")
_ORIGINAL_GET_FONT = getattr(font_manager, "_get_font", None)
# matplotlib's own cached font loader, undecorated, under a cache of this module's: the fonts it makes
# while _fonts_in_memory holds are kept here, never in matplotlib's cache
_MEMORY_GET_FONT = (functools.lru_cache(64)(font_manager._get_font.__wrapped__)
                    if hasattr(getattr(font_manager, "_get_font", None), "__wrapped__")
                    and getattr(font_manager, "ft2font", None) is ft2font else None)


@contextmanager
def _fonts_in_memory():
    """While it holds, the fonts matplotlib measures and draws text with read their glyphs from memory.

    matplotlib's ``FT2Font`` (3.11 and before) reads every glyph it loads through Python ``seek`` and ``read`` calls on
    the open font file (about ten system calls a glyph, and a glyph is loaded each time a string is
    measured or drawn): a quarter of the figures' CPU time went there. matplotlib's own fix maps the file
    into memory (matplotlib pull request 32064, after 3.11); until then, the fonts used inside this
    context are opened on the file's bytes (``io.BytesIO``), with matplotlib's own font loader, and kept in
    a cache of this module's, so the glyph loads make no system call and the figures' other formats, and
    any other use of matplotlib's fonts, keep matplotlib's own font objects (a PDF backend needs a font's
    file name). Without the loader this expects (another matplotlib), nothing changes.
    """
    if _MEMORY_GET_FONT is None:
        yield
        return
    font_manager.ft2font, font_manager._get_font = _FROM_MEMORY, _MEMORY_GET_FONT
    try:
        yield
    finally:
        font_manager.ft2font, font_manager._get_font = ft2font, _ORIGINAL_GET_FONT


# the digest of matplotlib 3.11's Axis._update_ticks, which _update_ticks_in_view follows
_TICKS_IN_VIEW = _source_digest(getattr(Axis, "_update_ticks", None)) == "122a695355d09d27"


def _update_ticks_in_view(axis) -> list:
    """What matplotlib 3.11's ``Axis._update_ticks`` returns, the ticks to draw (positions and labels
    updated), with ticks made and updated only for the locations it draws.

    matplotlib makes a tick (five artists) for every location the locator gives and updates each, then
    keeps those inside the view interval; a locator gives one or two outside it at each end (a quarter of
    the case figures' ticks). The labels are still formatted from every location (a formatter's offset and
    decimals depend on all of them), and a location is drawn by matplotlib's own test.

    ``axis``: the axis.
    """
    transform = axis.get_transform()
    low, high = axis.get_view_interval()
    if low > high:
        low, high = high, low
    interval = transform.transform([low, high])

    def drawn(loc) -> bool:
        try:
            return bool(mtransforms._interval_contains_close(interval, transform.transform(loc)))
        except AssertionError:  # a masked value some scales make
            return False

    ticks = []
    for kw, locator, locs, formatter, make in (
            (axis._major_tick_kw, axis.get_major_locator(), axis.get_majorticklocs, axis.major.formatter,
             axis.get_major_ticks),
            (axis._minor_tick_kw, axis.get_minor_locator(), axis.get_minorticklocs, axis.minor.formatter,
             axis.get_minor_ticks)):
        if not axis._tick_group_visible(kw) or isinstance(locator, NullLocator):
            continue
        where = locs()
        shown = [(loc, label) for loc, label in zip(where, formatter.format_ticks(where)) if drawn(loc)]
        for tick, (loc, label) in zip(make(len(shown)), shown):
            tick.update_position(loc)
            tick.label1.set_text(label)
            tick.label2.set_text(label)
            ticks.append(tick)
    return ticks


def _ticks_once(fig: Figure):
    """Let every axis of ``fig`` compute its ticks, and the boxes of their labels, once per state; returns
    the function that takes this off again.

    A layout pass asks each axis for its ticks (locator, formatter, an update of every tick) and their
    label boxes (the text extent of every label) several times over: for its tight box, for the axis
    label's place, for each of the four spines' extents, for the title's place; the drawing asks again.
    Between those calls nothing that decides them changes, so each axis keeps the last answer with the
    state it was computed in (view interval, the axes' box in pixels, locators, formatters and tick
    parameters) and computes again only when that state differs: the layout's two passes (the axes move
    between them) and the drawing each compute once. The pixels are the same (a test draws the figures
    with and without this); 0.85x of a figure's CPU time.

    ``fig``: the figure, modified until the returned function is called.
    """
    patched = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if not (hasattr(axis, "_update_ticks") and hasattr(axis, "_get_ticklabel_bboxes")):
                continue  # another matplotlib: nothing to patch, the drawing as it comes
            patched.append(axis)
            update, boxes = axis._update_ticks, axis._get_ticklabel_bboxes
            if _TICKS_IN_VIEW and axis.axes.name != "3d":
                update = functools.partial(_update_ticks_in_view, axis)
            last: dict = {}

            def state(axis=axis):
                return (tuple(axis.get_view_interval()), tuple(axis.axes.bbox.bounds), axis.get_scale(),
                        id(axis.major.locator), id(axis.major.formatter), id(axis.minor.locator),
                        id(axis.minor.formatter), repr(getattr(axis, "_major_tick_kw", None)),
                        repr(getattr(axis, "_minor_tick_kw", None)))

            def update_once(update=update, state=state, last=last):
                key = state()
                if last.get("ticks_key") != key:
                    last["ticks"] = update()
                    last["ticks_key"] = key
                return last["ticks"]

            def boxes_once(ticks, renderer=None, boxes=boxes, state=state, last=last):
                key = (state(), tuple(map(id, ticks)), id(renderer))
                if last.get("boxes_key") != key:
                    last["boxes"] = boxes(ticks, renderer)
                    last["boxes_key"] = key
                return last["boxes"]

            axis._update_ticks, axis._get_ticklabel_bboxes = update_once, boxes_once

    def restore():
        for axis in patched:
            del axis._update_ticks, axis._get_ticklabel_bboxes

    return restore


try:  # ISA-L's deflate: 6-7x zlib's speed at level 3 for the same bytes on these figures
    from isal.isal_zlib import compress as _deflate

    _PNG_LEVEL = 1  # ISA-L's level 1 (0-3): level 3 is 10x the time for 1 % fewer bytes
except ImportError:  # without it, zlib (the same format, any PNG reader reads both)
    from zlib import compress as _deflate

    _PNG_LEVEL = 3  # zlib's level 1 would be 0.9x the time at 2-4 % more bytes


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _write_png(fig: Figure, canvas: FigureCanvasAgg, path) -> None:
    """Draw ``fig`` on its Agg ``canvas`` and write it to ``path`` as an RGBA PNG, as matplotlib's own
    writer does.

    Every row of the canvas' RGBA buffer gets the PNG 'Up' filter (the difference to the row above: plots
    are mostly rows that repeat; an opaque figure's alpha bytes become zeros, which cost almost nothing
    compressed) and the rows go to ISA-L's deflate (:mod:`isal`, zlib where it is missing). Pillow's
    encoder tries the five filters on every row and keeps the best, half its time; taking the RGB bytes
    out of the RGBA buffer row by row for an RGB file took longer than this whole encoding. 4-10 ms a case
    figure against 25-75 ms for that RGB file with zlib at level 3, files 10-13 % larger; any PNG reader
    reads them (the tests read them with Pillow).

    ``fig``: the figure; ``canvas``: its Agg canvas; ``path``: the file to write.
    """
    canvas.draw()
    w, h = canvas.get_width_height(physical=True)
    rows = np.asarray(canvas.buffer_rgba()).reshape(h, 4 * w)  # the buffer itself, no copy
    filtered = np.empty((h, 4 * w + 1), dtype=np.uint8)
    filtered[:, 0] = 2  # filter type Up; the first row's 'above' is zeros
    filtered[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=filtered[1:, 1:])  # modulo 256, as the filter defines
    ppm = int(fig.dpi / 0.0254 + 0.5)  # pixels per metre
    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/".encode("latin-1")
    with open(path, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n")
        fh.write(_png_chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)))
        fh.write(_png_chunk(b"tEXt", b"Software\0" + software))
        fh.write(_png_chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1)))
        fh.write(_png_chunk(b"IDAT", _deflate(filtered, _PNG_LEVEL)))
        fh.write(_png_chunk(b"IEND", b""))


def _light_minor_ticks(fig: Figure):
    """Take the unlabelled minor ticks off every log axis of ``fig``; returns a function that, called after
    the layout, draws them as one collection of grid lines and one line of tick marks per axis, where and as
    matplotlib would have drawn them.

    matplotlib makes each tick five artists (two marks, a grid line, two labels) and updates them in every
    layout and drawing pass; the minor ticks of a log axis (six to eight a decade) were half the cost of the
    Bode and cross-fidelity figures. Their positions are taken after the layout, as a log locator's ticks
    depend on the axis length; they never change the layout (no labels; marks shorter than the major
    ones). Axes with labelled minor ticks (an axis spanning less than about a decade) keep them.

    ``fig``: the figure, modified in place.
    """
    found = []
    for ax in fig.axes:
        for axis, name in ((ax.xaxis, "x"), (ax.yaxis, "y")):
            if axis.get_scale() != "log" or not axis.get_visible():
                continue
            locator = axis.get_minor_locator()
            locs = _minor_locs(axis, locator)
            if locs.size == 0 or any(axis.get_minor_formatter().format_ticks(locs)):
                continue
            found.append((ax, axis, name, locator, axis.get_minor_ticks(1)[0]))
    for _, axis, _, _, _ in found:  # after the loop: shared axes share their locators
        axis.set_minor_locator(NullLocator())

    def draw_later():
        for ax, axis, name, locator, tick in found:
            locs = _minor_locs(axis, locator)
            zorder = axis.get_zorder()
            grid = tick.gridline
            if grid.get_visible():
                ends = np.array([0.0, 1.0])
                segs = [np.column_stack([np.full(2, v), ends] if name == "x" else [ends, np.full(2, v)]) for v in locs]
                lines = LineCollection(segs, colors=[grid.get_color()], linewidths=grid.get_linewidth(),
                                       linestyles=grid.get_linestyle(), alpha=grid.get_alpha(), zorder=zorder,
                                       transform=ax.get_xaxis_transform() if name == "x" else ax.get_yaxis_transform())
                lines.set_in_layout(False)
                ax.add_collection(lines, autolim=False)
            for mark, where in ((tick.tick1line, "tick1"), (tick.tick2line, "tick2")):
                if not mark.get_visible():
                    continue
                at = np.full(locs.size, 0.0 if where == "tick1" else 1.0)
                transform = ax.get_xaxis_transform(where) if name == "x" else ax.get_yaxis_transform(where)
                marks = Line2D(*((locs, at) if name == "x" else (at, locs)), linestyle="none",
                               marker=mark.get_marker(), markersize=mark.get_markersize(),
                               markeredgewidth=mark.get_markeredgewidth(), markeredgecolor=mark.get_markeredgecolor(),
                               color=mark.get_color(), zorder=zorder, clip_on=False, transform=transform)
                marks.set_in_layout(False)
                ax.add_line(marks)

    return draw_later


def _minor_locs(axis, locator) -> np.ndarray:
    """The minor tick positions that matplotlib draws on ``axis`` with the minor ``locator``: inside the view
    interval, without those on a major tick (``Axis.get_minorticklocs``' tolerance)."""
    lo, hi = sorted(axis.get_view_interval())
    locs = np.asarray(locator.tick_values(lo, hi), dtype=float)
    tr = axis.get_transform()
    t_lo, t_hi = sorted(tr.transform([lo, hi]))
    tol = (t_hi - t_lo) * 1e-5
    t = tr.transform(locs)
    major = tr.transform(np.asarray(axis.get_majorticklocs(), dtype=float))
    on_major = np.isclose(t[:, None], major[None, :], atol=tol, rtol=0.0).any(axis=1) if major.size else False
    inside = (t >= t_lo - tol) & (t <= t_hi + tol)
    return locs[inside & ~on_major]


def case_figures(result, out_dir, landscape=None, formats=("png", "svg"), progress=None) -> list[Path]:
    """Write every inspection figure of ``result`` into ``out_dir`` (created if missing) in each of
    ``formats``; the landscape figure only when ``landscape`` (a :class:`lumped.study.cases.Landscape`) is
    given. ``progress`` is called with (figures done, figures in all). Returns the written paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    formats = tuple(formats)
    if not formats:
        raise ValueError("no figure format given")
    conv = inspection.convergence(result)
    build = {"convergence": lambda: convergence_figure(result, conv),
             "landscape": lambda: landscape_figure(result, landscape, conv),
             "characteristics": lambda: characteristics_figure(result),
             "time_histories": lambda: time_histories_figure(result), "bode": lambda: bode_figure(result)}
    stems = case_figure_stems(result.case.name, landscape is not None)
    paths: list[Path] = []
    for k, (kind, stem) in enumerate(stems.items()):
        if progress is not None:
            progress(k, len(stems))
        with _gc_paused():
            paths += _save(build[kind](), out / stem, formats)
    if progress is not None:
        progress(len(stems), len(stems))
    return paths


def case_figure_stems(name: str, landscape: bool) -> dict[str, str]:
    """The file stems of the inspection figures :func:`case_figures` writes for the case ``name``, by
    figure kind, in the order it writes them; ``landscape``: whether the case has a landscape figure."""
    kinds = ["convergence"] + (["landscape"] if landscape else []) + ["characteristics", "time_histories", "bode"]
    return {k: f"{file_stem(name)}_{k}" for k in kinds}


# ------------------------------------------------------------------------------------------------------
# Full-vehicle verification (paper Fig. 36-39)

_MANOEUVRE_FIGURES = {"iso3888_1_dlc": "paper Fig. 36-39, CarMaker DLC"}


def _set_colours(names) -> dict[str, str]:
    """The sets' colours of :mod:`pipeline.palette` (the same in the report, the replay and the MCAP scene)."""
    return {n: hex_colour(c) for n, c in set_colours(names).items()}


def verification_figure(manoeuvre: str, runs: dict) -> Figure:
    """Roll angle, roll rate, lateral acceleration and handwheel angle against time for each suspension
    set in one manoeuvre (``runs``: set name -> RunRecord)."""
    fig = Figure(figsize=(11, 9.5), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    deg = 180.0 / math.pi
    panels = (("roll", deg, "roll angle [deg]", "peak_roll", "deg"),
              ("roll_rate", deg, "roll rate [deg/s]", "peak_roll_rate", "deg/s"),
              ("ay", 1.0, "lateral acceleration [m/s²]", "peak_ay", "m/s²"),
              ("steer_handwheel", deg, "handwheel angle [deg]", None, ""))
    colours = _set_colours(runs)
    for name, rec in runs.items():
        colour = colours[name]
        for ax, (sig, k, _, peak, unit) in zip(axes, panels):
            label = name
            if peak is not None and rec.summary.get(peak) is not None:
                label = f"{name} (peak {fmt(rec.summary[peak] * k, unit)})"
            ax.plot(rec.t, rec[sig] * k, color=colour, lw=1.2, label=label)
    for ax, (_, _, ylabel, _, _) in zip(axes, panels):
        ax.set_ylabel(ylabel)
        _grid(ax)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    where = _MANOEUVRE_FIGURES.get(manoeuvre, "no counterpart in the paper")
    fig.suptitle(f"{manoeuvre}: full-vehicle verification of the suspension sets ({where})")
    return fig


def verification_summary_figure(records: dict) -> Figure:
    """Peak and r.m.s. roll angle and roll rate of every set in every manoeuvre, as grouped bars.

    ``records``: manoeuvre -> set name -> RunRecord.
    """
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2)
    deg = 180.0 / math.pi
    keys = (("peak_roll", "peak roll angle [deg]"), ("rms_roll", "r.m.s. roll angle [deg]"),
            ("peak_roll_rate", "peak roll rate [deg/s]"), ("rms_roll_rate", "r.m.s. roll rate [deg/s]"))
    manoeuvres = list(records)
    sets = list(next(iter(records.values())))
    width = 0.8 / max(1, len(sets))
    colours = _set_colours(sets)
    for ax, (key, label) in zip(axes.ravel(), keys):
        for j, name in enumerate(sets):
            vals = [records[m][name].summary.get(key, float("nan")) * deg for m in manoeuvres]
            xs = np.arange(len(manoeuvres)) + (j - (len(sets) - 1) / 2) * width
            ax.bar(xs, vals, width=width, color=colours[name], label=name)
        ax.set_xticks(np.arange(len(manoeuvres)), manoeuvres, fontsize=8)
        ax.set_ylabel(label)
        _grid(ax)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Roll of the suspension sets in the verification manoeuvres (paper: the nonlinear optimum "
                 "rolls least)")
    return fig


def segments_figure(manoeuvre: str, runs: dict) -> Figure:
    """A run made of several tests (fishhook entry speeds, sine-with-dwell amplitudes): the roll angle of
    every set in each test on its own time axis (from 1 s before the test's window to 0.5 s after it), one
    panel per test in the order run, with each set's verdict in the legend.

    ``manoeuvre``: the manoeuvre's name (the title); ``runs``: set name -> RunRecord whose summary has
    ``segments``.
    """
    labels: list[str] = []
    for rec in runs.values():
        labels += [seg["label"] for seg in rec.summary.get("segments", []) if seg["label"] not in labels]
    cols = min(4, max(1, len(labels)))
    rows = -(-len(labels) // cols)
    fig = Figure(figsize=(3.6 * cols + 1.0, 2.5 * rows + 1.2), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    colours = _set_colours(runs)
    deg = 180.0 / math.pi
    for k, label in enumerate(labels):
        ax = axes[k // cols, k % cols]
        for name, rec in runs.items():
            seg = next((s for s in rec.summary.get("segments", []) if s["label"] == label), None)
            if seg is None:
                continue
            t0, t1 = seg["window_start"], seg["window_end"]
            # up to 0.5 s after the window, but not into the next test (a new world, at rest)
            starts = [e["t"] for e in rec.events if e.get("kind") == "segment" and e["t"] > t0]
            w = (rec.t >= t0 - 1.0) & (rec.t <= t1 + 0.5) & (rec.t < min(starts, default=math.inf))
            verdict = seg.get("outcome", "passed" if seg.get("passed") else "failed").replace("_", " ")
            ax.plot(rec.t[w] - t0, rec["roll"][w] * deg, color=colours[name], lw=1.2,
                    linestyle="-" if seg.get("passed") else "--", label=f"{name}: {verdict}")
        ax.axvline(0.0, color="0.6", lw=0.6)
        ax.set_title(label, fontsize=9)
        ax.legend(fontsize=7, loc="best")
        _grid(ax)
        ax.set_ylabel("roll angle [deg]", fontsize=8)
        if k // cols == rows - 1:
            ax.set_xlabel("time from the first steer [s]")
    for k in range(len(labels), rows * cols):
        axes[k // cols, k % cols].set_visible(False)
    fig.suptitle(f"{manoeuvre}: roll angle in each test (dashed: the test failed; "
                 f"{_MANOEUVRE_FIGURES.get(manoeuvre, 'no counterpart in the paper')})")
    return fig


def verification_figure_names(records: dict) -> list[str]:
    """File stems :func:`verification_figures` writes for ``records`` (manoeuvre -> set -> RunRecord)."""
    names = [f"{file_stem(m)}_{'segments' if _segmented(runs) else 'roll'}" for m, runs in records.items()]
    return names + (["verification_roll_summary"] if records else [])


def _segmented(runs: dict) -> bool:
    return any(rec.summary.get("segments") for rec in runs.values())


def verification_figures(records: dict, out_dir, formats=("png", "svg"), progress=None) -> list[Path]:
    """``records``: manoeuvre -> set name -> RunRecord. Writes one figure per manoeuvre (``<manoeuvre>_roll``,
    the time histories; or, for a run made of several tests, ``<manoeuvre>_segments``, one panel per test)
    and one summary bar chart (``verification_roll_summary``). ``progress`` is called with (figures done,
    figures in all).

    ``out_dir``: the folder to write into (created); ``formats``: the file formats, one file per format.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    names = verification_figure_names(records)
    for k, (manoeuvre, runs) in enumerate(records.items()):
        if progress is not None:
            progress(k, len(names))
        with _gc_paused():
            fig = segments_figure(manoeuvre, runs) if _segmented(runs) else verification_figure(manoeuvre, runs)
            paths += _save(fig, out / names[k], formats)
    if records:
        if progress is not None:
            progress(len(names) - 1, len(names))
        with _gc_paused():
            paths += _save(verification_summary_figure(records), out / "verification_roll_summary", formats)
    if progress is not None:
        progress(len(names), len(names))
    return paths


# ------------------------------------------------------------------------------------------------------
# Beyond the paper: Pareto fronts

_OBJECTIVE_LABELS = {"comfort": "comfort: Wk r.m.s. body acceleration", "road_holding": "road holding: r.m.s. "
                     "dynamic tyre load", "travel": "r.m.s. suspension travel", "roll": "r.m.s. body roll"}


def _objective_axis(name: str, unit: str) -> tuple[float, str]:
    factor, label = _display(unit)
    return factor, f"{_OBJECTIVE_LABELS.get(name, name)} [{label}]"


def pareto_figure(result) -> Figure:
    """The front of ``result`` (a :class:`lumped.study.pareto.ParetoResult`) in objective space (each pair of objectives
    for three), every point coloured by the first design variable, with the knee, the SQP weighted-sum
    optimum and the start marked; and the front's designs in the plane of the first two design variables."""
    obj, units = result.objectives, result.units
    pairs = [(0, 1)] if len(obj) == 2 else [(0, 1), (0, 2), (1, 2)]
    n_panels = len(pairs) + (1 if result.x.shape[1] >= 2 else 0)
    fig = Figure(figsize=(5.2 * n_panels, 5.0), layout="constrained")
    axes = fig.subplots(1, n_panels, squeeze=False)[0]
    names = result.case.design.names
    colour = result.x[:, 0]
    k = result.knee
    for ax, (i, j) in zip(axes, pairs):
        fi, li = _objective_axis(obj[i], units[i])
        fj, lj = _objective_axis(obj[j], units[j])
        order = np.argsort(result.f[:, i], kind="stable")
        if len(obj) == 2:
            ax.plot(result.f[order, i] * fi, result.f[order, j] * fj, "-", color="0.7", linewidth=0.8, zorder=1)
        sc = ax.scatter(result.f[:, i] * fi, result.f[:, j] * fj, c=colour, cmap="viridis", s=14, zorder=2,
                        label=f"front ({len(result.f)} non-dominated designs)")
        ax.plot(result.start_f[i] * fi, result.start_f[j] * fj, "o", color=COLOURS["initial"], markeredgecolor="w",
                markersize=10, zorder=3, label="start design")
        ax.plot(result.sqp_f[i] * fi, result.sqp_f[j] * fj, "D", color=COLOURS["optimum"], markeredgecolor="w",
                markersize=9, zorder=4, label="SQP weighted-sum optimum (equal weights)")
        ax.plot(result.f[k, i] * fi, result.f[k, j] * fj, "*", color="k", markeredgecolor="w", markersize=17,
                zorder=5, label="knee")
        ax.set_xlabel(li)
        ax.set_ylabel(lj)
        _grid(ax)
        ax.legend(fontsize=8, loc="upper right", framealpha=0.85)
    fig.colorbar(sc, ax=axes[len(pairs) - 1], shrink=0.85,
                 label=f"{VARIABLE_LABELS.get(names[0], names[0])} [-]")
    if n_panels > len(pairs):
        ax = axes[-1]
        lo, hi = result.case.design.lower, result.case.design.upper
        ax.scatter(result.x[:, 0], result.x[:, 1], c=colour, cmap="viridis", s=14, label="front designs")
        ax.plot(result.start[0], result.start[1], "o", color=COLOURS["initial"], markeredgecolor="w", markersize=10,
                label="start design")
        ax.plot(result.sqp.x[0], result.sqp.x[1], "D", color=COLOURS["optimum"], markeredgecolor="w", markersize=9,
                label="SQP weighted-sum optimum")
        ax.plot(result.x[k, 0], result.x[k, 1], "*", color="k", markeredgecolor="w", markersize=17, label="knee")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel(f"{VARIABLE_LABELS.get(names[0], names[0])} [-]")
        ax.set_ylabel(f"{VARIABLE_LABELS.get(names[1], names[1])} [-]")
        ax.set_title("the front's designs (design space, bounds as axes)", fontsize=9)
        _grid(ax)
        ax.legend(fontsize=8, loc="best", framealpha=0.85)
    how = "exact variances from the Lyapunov equation" if result.exact else "simulated"
    fig.suptitle(f"{result.case.name}: Pareto front of {', '.join(obj)} (no counterpart in the paper)\n"
                 f"NSGA-II (pymoo), population {result.population} x {result.generations} generations, seed "
                 f"{result.seed}, {result.n_evaluations} designs scored ({how}), {result.wall_time:.1f} s",
                 fontsize=10)
    return fig


def pareto_figures(result, out_dir, formats=("png", "svg")) -> list[Path]:
    """Write :func:`pareto_figure` of ``result`` as ``pareto.<format>`` into ``out_dir``, one file per entry
    of ``formats``."""
    return _save(pareto_figure(result), Path(out_dir) / "pareto", tuple(formats))


# ------------------------------------------------------------------------------------------------------
# Design sweeps (suspopt sweep)

_MAX_PANELS = 6


def _pareto(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices of the points not dominated in (a, b), both to be minimised, ordered by a."""
    order = np.lexsort((b, a))
    keep, best = [], math.inf
    for i in order:
        if b[i] < best:
            keep.append(i)
            best = b[i]
    return np.array(keep, dtype=int)


def sweep_objective_figure(table: dict, variables: list[str], labels: list[str], title: str,
                           start: dict | None = None) -> Figure:
    """The case's objective over the swept design variables, one panel per operating point (the first
    six): a map over the first two variables (a line over one; a grid as coloured cells, a sample as
    coloured points), failed designs in grey, the best design and the case's start design (``start``:
    {variable: value}, drawn where the swept variables hold it) marked.

    ``table``: the sweep's table as columns (``operating_point``, ``objective`` and the variables);
    ``variables``: the swept design variables; ``labels``: the operating points' labels, by index; ``title``:
    the figure title.
    """
    from matplotlib import colormaps

    ops = sorted(set(table["operating_point"].tolist()))[:_MAX_PANELS]
    n = len(ops)
    cols = min(3, n)
    rows = -(-n // cols)
    fig = Figure(figsize=(4.6 * cols, 3.8 * rows), layout="constrained")
    finite = table["objective"][np.isfinite(table["objective"])]
    lo, hi = (float(np.min(finite)), float(np.max(finite))) if finite.size else (0.0, 1.0)
    cmap = colormaps["viridis"].with_extremes(bad="0.82")
    mappable = None
    for k, o in enumerate(ops):
        ax = fig.add_subplot(rows, cols, k + 1)
        sel = table["operating_point"] == o
        x, f = table[variables[0]][sel], table["objective"][sel]
        ok = np.isfinite(f)
        if len(variables) == 1:
            order = np.argsort(x)
            ax.plot(x[order], f[order], color=COLOURS["optimum"])
            ax.plot(x[~ok], np.full((~ok).sum(), lo), "x", color="0.5", label="failed")
            ax.set_ylabel("objective [-]")
            best = (x[ok][np.argmin(f[ok])], np.min(f[ok])) if ok.any() else None
        else:
            y = table[variables[1]][sel]
            ux, uy = np.unique(x), np.unique(y)
            if len(variables) == 2 and ux.size * uy.size == x.size:  # a full grid: coloured cells
                grid = np.full((uy.size, ux.size), np.nan)
                grid[np.searchsorted(uy, y), np.searchsorted(ux, x)] = f
                mappable = ax.pcolormesh(ux, uy, grid, shading="nearest", cmap=cmap, vmin=lo, vmax=hi,
                                         rasterized=True)
            else:
                size = float(np.clip(8000.0 / max(1, x.size), 4.0, 120.0))
                mappable = ax.scatter(x[ok], y[ok], c=f[ok], s=size, vmin=lo, vmax=hi, cmap=cmap,
                                      rasterized=True, linewidths=0)
                ax.scatter(x[~ok], y[~ok], s=size, color="0.6", marker="x", linewidths=0.8, rasterized=True)
            ax.set_ylabel(VARIABLE_LABELS.get(variables[1], variables[1]) + " [-]")
            best = (x[ok][np.argmin(f[ok])], y[ok][np.argmin(f[ok])]) if ok.any() else None
        if best is not None:
            ax.plot(*best, marker="*", ms=14, color=COLOURS["optimum"], mec="white", ls="none",
                    label=f"best {np.min(f[ok]):.4g}")
        if start and len(variables) > 1 and all(v in start for v in variables[:2]):
            ax.plot(start[variables[0]], start[variables[1]], marker="X", ms=10, color="white", mec="black",
                    ls="none", label="the case's start design")
        ax.legend(loc="best", fontsize=8)
        ax.set_xlabel(VARIABLE_LABELS.get(variables[0], variables[0]) + " [-]")
        failed = int((~ok).sum())
        ax.set_title(labels[o] + (f"\n{failed} of {ok.size} designs failed (grey)" if failed else ""), fontsize=9)
        _grid(ax)
    if mappable is not None:
        fig.colorbar(mappable, ax=fig.axes, label="objective [-] (each term scaled by its start-design value)",
                     shrink=0.9)
    fig.suptitle(title, fontsize=10)
    return fig


def sweep_tradeoff_figure(table: dict, labels: list[str], title: str) -> Figure:
    """Comfort (Wk-weighted r.m.s. body acceleration) against road holding (tyre force change) of every
    design, coloured by operating point, with each point's Pareto front.

    ``table``: the sweep's table as columns (``operating_point``, ``a_w``, ``tyre_force_change``); ``labels``:
    the operating points' labels, by index; ``title``: the figure title.
    """
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    ok = np.isfinite(table["a_w"]) & np.isfinite(table["tyre_force_change"])
    ops = sorted(set(table["operating_point"].tolist()))
    for k, o in enumerate(ops[:len(VARIABLE_COLOURS)]):
        sel = ok & (table["operating_point"] == o)
        a, b = table["tyre_force_change"][sel] * 1e-3, table["a_w"][sel]
        colour = VARIABLE_COLOURS[k]
        ax.scatter(a, b, s=4, color=colour, alpha=0.35, rasterized=True, linewidths=0)
        if a.size:
            front = _pareto(a, b)
            ax.plot(a[front], b[front], color=colour, lw=1.6, label=f"{labels[o]} (Pareto front)")
    ax.set_xlabel("tyre force change max - min [kN]")
    ax.set_ylabel("Wk-weighted r.m.s. body acceleration [m/s²]")
    ax.legend(fontsize=8)
    _grid(ax)
    ax.set_title(_wrap(title, 6.4 - 1.0, 10), fontsize=10)
    return fig


def sweep_figures(table_path, cfg, out_dir, formats=("png",)) -> list[Path]:
    """The summary figures of a sweep (``sweep_objective``, ``sweep_tradeoff``) from its Parquet table.

    ``table_path``: the sweep's Parquet table; ``cfg``: its configuration; ``out_dir``: the folder to write
    into; ``formats``: the file formats, one file per format.
    """
    import pyarrow.parquet as pq

    names = list(cfg.design.names)
    t = pq.read_table(table_path, columns=["operating_point", "objective", "a_w", "tyre_force_change", *names])
    table = {k: t.column(k).to_numpy(zero_copy_only=False) for k in t.column_names}  # nulls -> NaN
    labels = [op.label() for op in cfg.operating_points]
    title = f"sweep of case {cfg.case.name}: {cfg.n_designs} designs ({cfg.sampling})"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = dict(zip(cfg.case.design.names, cfg.case.start)) if cfg.case.start != "previous" else None
    paths = _save(sweep_objective_figure(table, names, labels, title, start), out / "sweep_objective", formats)
    paths += _save(sweep_tradeoff_figure(table, labels, title), out / "sweep_tradeoff", formats)
    return paths


# ------------------------------------------------------------------------------------------------------
# Cross-fidelity ride (fullcar_bullet.ride_compare)

_FRF_PANELS = (("front", "front: body above the FL wheel / left track", "m/s² per m"),
               ("rear", "rear: rear axle line / mean track", "m/s² per m"),
               ("roll", "roll: body roll / antisymmetric height", "rad per m"))


def cross_fidelity_frf_figure(block: dict) -> Figure:
    """|H1| of the full car (solid) over the lumped models' (dashed), with the full car's coherence, per
    load state (rows) and transfer function (columns) of a ``cross_fidelity`` block."""
    states = [ls for ls, b in block["load_states"].items() if "frf" in b]
    fig = Figure(figsize=(13.0, 3.2 * max(1, len(states))), layout="constrained")
    axes = fig.subplots(max(1, len(states)), 3, squeeze=False)
    for row, ls in zip(axes, states):
        frf = block["load_states"][ls]["frf"]
        for ax, (key, title, unit) in zip(row, _FRF_PANELS):
            d = frf[key]
            f, fl = np.asarray(d["f"]), np.asarray(d["f_lumped"])
            w, wl = (f >= 0.3) & (f <= 25.0), (fl >= 0.3) & (fl <= 25.0)
            ax.loglog(f[w], np.asarray(d["full_car"])[w], color="#d62728", label="full car (H1)")
            ax.loglog(fl[wl], np.asarray(d["lumped"])[wl], color="#1f77b4", ls="--",
                      label="quarter car" if key == "front" else "half car")
            twin = ax.twinx()
            twin.semilogx(f[w], np.asarray(d["coherence"])[w], color="0.6", lw=0.8)
            twin.set_ylim(0.0, 1.05)
            twin.set_ylabel("coherence (full car)", color="0.45")
            ax.set_title(f"{title} ({ls})", fontsize=9)
            ax.set_xlabel("frequency [Hz]")
            ax.set_ylabel(f"|H| [{unit}]")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{block['manoeuvre']}: transfer functions of the '{block['reference_set']}' set, full car "
                 f"against the lumped models at {block['speed']:.1f} m/s")
    return fig


def cross_fidelity_change_figure(block: dict) -> Figure:
    """Relative change of each compared metric against the reference set, lumped (hatched) beside the full
    car (solid), per load state, of the ``cross_fidelity`` block ``block``."""
    states = list(block["load_states"])
    sets = [s for s in block["sets"] if s != block["reference_set"]] or list(block["sets"])
    colours = _set_colours(block["sets"])
    fig = Figure(figsize=(12.0, 3.4 * len(states)), layout="constrained")
    axes = fig.subplots(len(states), 1, squeeze=False)[:, 0]
    first = block["load_states"][states[0]]["sets"][block["reference_set"]]
    metrics = list(first["change"]["lumped"])
    width = 0.8 / (2 * len(sets))
    for ax, ls in zip(axes, states):
        b = block["load_states"][ls]["sets"]
        for k, s in enumerate(sets):
            x = np.arange(len(metrics)) + (2 * k) * width - 0.4 + width / 2
            lumped = [100 * b[s]["change"]["lumped"][m] for m in metrics]
            full = [100 * b[s]["change"]["full_car"][m] for m in metrics]
            ax.bar(x, lumped, width, color=colours[s], alpha=0.45, hatch="//", edgecolor=colours[s],
                   label=f"{s}: lumped")
            ax.bar(x + width, full, width, color=colours[s], label=f"{s}: full car")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_xticks(np.arange(len(metrics)), [textwrap.fill(m.replace("_", " "), 18) for m in metrics], fontsize=8)
        ax.set_ylabel(f"change vs '{block['reference_set']}' [%]")
        agree = block["load_states"][ls]["agree"]
        ax.set_title(f"{ls}: rankings {'agree' if agree else 'differ'} between the fidelities", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.suptitle(f"{block['manoeuvre']}: change against '{block['reference_set']}' in each fidelity")
    return fig


def cross_fidelity_figures(block: dict, out_dir, stem: str, formats=("png",)) -> list[Path]:
    """Write ``<stem>_cross_fidelity_frf`` and ``<stem>_cross_fidelity_changes`` of a ``cross_fidelity``
    block to ``out_dir`` in each of ``formats``; returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in (("frf", cross_fidelity_frf_figure), ("changes", cross_fidelity_change_figure)):
        with _gc_paused():
            paths += _save(make(block), out_dir / f"{stem}_cross_fidelity_{name}", formats)
    return paths


# Beyond the paper: the damper shape optimum

def shape_figure(result) -> Figure:
    """``result`` (a :class:`lumped.study.shape.ShapeResult`): the optimised curve against the best scaled curve, the
    shipped curve and the knee fit it started from, with the force limits; the rebound/compression ratio
    against its band; and the objective terms of both optima relative to the start design."""
    spec, case = result.spec, result.case
    fig = Figure(figsize=(16.0, 5.2), layout="constrained")
    ax, axr, axo = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.3, 1.0, 0.8]})
    vm = spec.v_max
    v = np.linspace(-1.1 * vm, 1.1 * vm, 881)
    base = result.scaled.problem.base.leg.damper
    scaled = result.scaled.problem.params(result.scaled.x).leg.damper
    start = spec.shape(result.start_params).table()
    table = result.shape.table()
    curves = [("shipped curve (scale 1)", base, COLOURS["base"], "-"),
              (f"best scaled curve ({_scale_text(result.scaled.axle_setting.damper_scale)})", scaled,
               COLOURS["initial"], "-"),
              ("knee fit of the best scaled curve (shape start)", start, "0.55", "--"),
              ("shape optimum", table, COLOURS["optimum"], "-")]
    for label, c, colour, ls in curves:
        ax.plot(v, c.force_array(v) * 1e-3, ls, color=colour, linewidth=2.0 if "optimum" in label else 1.3,
                label=label)
    kv, kf = result.shape.knots()
    ax.plot(kv, kf * 1e-3, "o", color=COLOURS["optimum"], markersize=4, label="knots of the optimum's table")
    for sign, limit in ((1.0, spec.force_limit[0]), (-1.0, spec.force_limit[1])):
        ax.plot([sign * vm], [sign * limit * 1e-3], "v" if sign > 0 else "^", color="k", markersize=9,
                label="force limits at v_max" if sign > 0 else None)
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    ax.axvline(0.0, color="0.6", linewidth=0.6)
    ax.set_xlabel("damper velocity [m/s] (compression positive)")
    ax.set_ylabel("damper force [kN]")
    kinds = f"compression {result.shape.compression.kind}, rebound {result.shape.rebound.kind}"
    ax.set_title(f"force-velocity curves ({kinds})", fontsize=9)
    _grid(ax)
    ax.legend(fontsize=7.5, loc="upper left", framealpha=0.85)
    vp = np.linspace(0.02, vm, 300)
    for label, c, colour, ls in curves:
        axr.plot(vp, -c.force_array(-vp) / c.force_array(vp), ls, color=colour,
                 linewidth=2.0 if "optimum" in label else 1.3)
    lo, hi = spec.ratio
    axr.axhspan(lo, hi, color="#2ca02c", alpha=0.10, label=f"allowed band [{lo:g}, {hi:g}]")
    for vr in spec.ratio_velocities:
        axr.axvline(vr, color="#2ca02c", linewidth=0.8, linestyle=":")
    axr.plot([], [], ":", color="#2ca02c", label="where the band applies")
    axr.set_xlabel("damper velocity [m/s]")
    axr.set_ylabel("rebound force / compression force [-]")
    axr.set_title("rebound/compression ratio", fontsize=9)
    axr.set_ylim(0.0, max(hi * 1.15, 1.0))
    _grid(axr)
    axr.legend(fontsize=7.5, loc="upper right", framealpha=0.85)
    terms = [t.name for t in case.terms]
    start_terms = result.scaled.start_terms
    width = 0.38
    xs = np.arange(len(terms) + 1)
    for k, (label, t, value, colour) in enumerate((
            ("best scaled curve", result.scaled.optimisation.terms, result.scaled_value, COLOURS["initial"]),
            ("shape optimum", result.terms, result.value, COLOURS["optimum"]))):
        rel = [t[n] / start_terms[n] for n in terms] + [value / result.scaled.objective.combine(start_terms)]
        bars = axo.bar(xs + (k - 0.5) * width, rel, width, color=colour, label=label)
        axo.bar_label(bars, labels=[f"{r:.3f}" for r in rel], fontsize=7, padding=2)
    axo.axhline(1.0, color="0.4", linewidth=0.8)
    axo.set_xticks(xs, [n.replace("_", " ") for n in terms] + ["objective I"], fontsize=8)
    axo.set_ylabel("relative to the start design [-]")
    axo.set_ylim(0.0, 1.25)
    axo.set_title(f"objective: shape {100 * result.improvement:+.2f} % against the best scaled curve", fontsize=9)
    _grid(axo)
    axo.legend(fontsize=7.5, loc="lower right", framealpha=0.85)
    holds = "every constraint holds" if result.constraints["all_hold"] else "A CONSTRAINT IS VIOLATED"
    from lumped.study.shape import scaled_constraints_text
    fig.suptitle(_wrap(f"{case.name}: damper shape under manufacturing constraints (the paper's outlook; no "
                       f"figure in the paper)\n{result.axle} axle; optimum: {holds}\nthe best scaled curve "
                       f"{scaled_constraints_text(result.scaled_constraints)}", 16.0 - 0.4, 10), fontsize=10)
    return fig


def shape_figures(result, out_dir, formats=("png", "svg")) -> list[Path]:
    """Write :func:`shape_figure` of ``result`` as ``<case>_shape.<format>`` into ``out_dir``, one file per
    entry of ``formats``."""
    return _save(shape_figure(result), Path(out_dir) / f"{file_stem(result.case.name)}_shape", tuple(formats))


# ------------------------------------------------------------------------------------------------------
# Beyond the paper: the robust optimum against each operating point's own optimum

def robust_figure(result) -> Figure:
    """A :class:`lumped.study.robust.RobustResult` ``result``: per operating point, its objective I_p at the
    start, at its own optimum and at the robust optimum, with the regret; and the design space with every
    point's own optimum and the robust one."""
    rows = result.rows()
    names = result.case.design.names
    fig = Figure(figsize=(15.0, 5.4), layout="constrained")
    ax, axd = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.6, 1.0]})
    xs = np.arange(len(rows))
    width = 0.27
    for k, (key, label, colour) in enumerate((("start_objective", "start design", COLOURS["base"]),
                                              ("own_objective", "the point's own optimum", COLOURS["initial"]),
                                              ("robust_objective", "robust optimum", COLOURS["optimum"]))):
        ax.bar(xs + (k - 1) * width, [r[key] for r in rows], width, color=colour, label=label)
    lo = min(min(r["own_objective"] for r in rows), min(r["robust_objective"] for r in rows))
    hi = max(r["start_objective"] for r in rows)
    ax.set_ylim(lo - 0.15 * (hi - lo), hi + 0.25 * (hi - lo))
    for x, r in zip(xs, rows):
        ax.annotate(f"{100 * r['regret']:+.1f} %", (x + width, r["robust_objective"]), ha="center",
                    va="bottom", fontsize=7, xytext=(0, 2), textcoords="offset points", color=COLOURS["optimum"])
    ax.set_xticks(xs, [r["label"].replace(" / ", "\n") for r in rows], fontsize=7.5)
    ax.set_ylabel("point objective I_p (terms normalised by the start design at that point) [-]")
    ax.set_title("per operating point (labels: the robust optimum's regret against the point's own optimum)",
                 fontsize=9)
    _grid(ax)
    ax.legend(fontsize=8, loc="upper right", framealpha=0.85)
    markers = {"A": "o", "B": "s", "C": "^", "D": "D", "E": "v", "F": "P", "G": "X", "H": "*"}
    states = list(dict.fromkeys(r["load_state"] for r in rows))
    speeds = sorted({r["speed_m_s"] for r in rows})
    for r in rows:
        x, y = (r["own_optimum"][n] for n in names[:2]) if len(names) >= 2 else (r["own_optimum"][names[0]], 0.0)
        colour = VARIABLE_COLOURS[states.index(r["load_state"]) % len(VARIABLE_COLOURS)]
        size = 30 + 50 * speeds.index(r["speed_m_s"])
        axd.scatter([x], [y], s=size, marker=markers.get(r["road_class"], "o"), color=colour, alpha=0.8,
                    edgecolors="k", linewidths=0.5)
    xr = result.x
    axd.scatter([xr[0]], [xr[1] if len(xr) > 1 else 0.0], s=260, marker="*", color=COLOURS["optimum"],
                edgecolors="k", linewidths=0.8, zorder=5, label="robust optimum")
    axd.scatter([result.case.start[0]], [result.case.start[1] if len(xr) > 1 else 0.0], s=80, marker="x",
                color="k", label="start design")
    for i, s in enumerate(states):
        axd.scatter([], [], color=VARIABLE_COLOURS[i % len(VARIABLE_COLOURS)], label=f"own optimum, {s}")
    for c in dict.fromkeys(r["road_class"] for r in rows):
        axd.scatter([], [], marker=markers.get(c, "o"), color="0.6", label=f"class {c}")
    axd.scatter([], [], s=30, color="0.6", label=f"small: {speeds[0]:g} m/s, large: {speeds[-1]:g} m/s")
    (lx, hx), *rest = result.case.design.bounds
    axd.set_xlim(lx, hx)
    if rest:
        axd.set_ylim(*rest[0])
        axd.set_ylabel(f"{names[1]} scale [-]")
    axd.set_xlabel(f"{names[0]} scale [-]")
    axd.set_title("design space: each point's own optimum and the robust one", fontsize=9)
    _grid(axd)
    axd.legend(fontsize=7, loc="best", framealpha=0.85)
    fig.suptitle(f"{result.case.name}: robust optimum ({result.spec.describe()}) against each operating point's "
                 "own optimum (beyond the paper; no figure in the paper)", fontsize=10)
    return fig


def robust_figures(result, out_dir, formats=("png", "svg")) -> list[Path]:
    """Write :func:`robust_figure` of ``result`` as ``<case>_robust.<format>`` into ``out_dir`` in the
    ``formats`` given."""
    return _save(robust_figure(result), Path(out_dir) / f"{file_stem(result.case.name)}_robust", tuple(formats))
