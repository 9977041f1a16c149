"""Inspection data and figures of the optimisation cases, on shortened runs of the presets.

Evidence used: the analytic frequency response of the linear models (state space), physical limits
(a suspension follows the road at 0 Hz; a spring carries the static load at the static position),
the definition of the eq. 25 scaling (scaled curve = base curve x factor), consistency with the
optimiser's own records, and the written files themselves.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lumped.study import cases, inspection
from lumped.vehicle.description import GRAVITY


def short(name, **kw):
    return cases.load_case(name).with_options(duration=6.0, transient_cut=2.0, **kw)


@pytest.fixture(scope="module")
def qc_linear():
    return cases.run_case(short("qc_linear_random"))


@pytest.fixture(scope="module")
def hc_linear():
    return cases.run_case(short("hc_linear"))


@pytest.fixture(scope="module")
def hc_nonlinear():
    return cases.run_case(short("hc_nonlinear"))


@pytest.fixture(scope="module")
def hc_roll(hc_nonlinear):
    return cases.run_case(short("hc_roll"), previous=hc_nonlinear)


# ------------------------------------------------------------------------------------------------------
# Frequency responses

@pytest.mark.parametrize("which", ["qc_linear", "hc_linear"])
def test_linear_chirp_estimate_matches_state_space(which, request):
    """Linear designs on the 5 mm chirp: no stop contact or lift-off, and the estimate from the simulated
    record equals the analytic response within 1 % over 0.1-20 Hz, every channel, both designs
    (measured: 2e-6; the simulation samples the road at the RK4 half steps)."""
    res = request.getfixturevalue(which)
    d = inspection.frequency_responses(res)
    names = {c["name"] for c in d["channels"]}
    assert names == ({"body", "wheel"} if res.case.model == "quarter" else {"body", "wheel", "roll"})
    assert d["f"][0] >= 0.1 and d["f"][-1] <= 20.0 and d["f"].size > 500
    for key in ("initial", "optimum"):
        assert d["linear"][key] and d["linear_regime"][key], d["regime_events"][key]
        for name in names:
            est, ana = d["estimate"][key][name], d["analytic"][key][name]
            rel = np.abs(est - ana) / np.abs(ana)
            assert rel.max() < 0.01, (key, name, rel.max())
            assert d["max_relative_error"][key][name] == pytest.approx(rel.max())
            assert abs(ana[0]) == pytest.approx(1.0, abs=0.02)  # follows the road (roll: road roll) at 0.1 Hz


def test_linear_designs_differ_in_their_response(qc_linear):
    """The optimised design is not the initial one, and the Bode data show it."""
    d = inspection.frequency_responses(qc_linear)
    a, b = d["analytic"]["initial"]["body"], d["analytic"]["optimum"]["body"]
    assert np.max(np.abs(a - b) / np.abs(a)) > 0.05


def test_nonlinear_estimate_follows_the_road_at_low_frequency(hc_nonlinear):
    """Nonlinear half car (no analytic response): below 0.2 Hz the body and the axle follow the road, so
    |H| is 1 within 3 %. This holds only because the odd part of the response is analysed: the
    asymmetric damper pumps the body's mean position down by about 10 mm as the sweep passes wheel hop,
    which put +-2 dB of error into these bins of the plain Y/U estimate."""
    d = inspection.frequency_responses(hc_nonlinear)
    low = d["f"] < 0.2
    for key in ("initial", "optimum"):
        assert not d["linear"][key] and d["analytic"][key] is None
        assert key not in d["max_relative_error"]
        for name in ("body", "wheel", "roll"):
            h = d["estimate"][key][name]
            assert np.all(np.isfinite(h))
            np.testing.assert_allclose(np.abs(h[low]), 1.0, atol=0.03)
            fb, hb = d["smoothed"]["f"][key], d["smoothed"][key][name]
            assert fb[0] >= 0.1 and fb[-1] <= 20.0 and np.all(np.diff(fb) > 0)
            assert fb.size < d["f"].size
            assert hb[0] == pytest.approx(h[0], rel=1e-12)  # at 0.1 Hz the bins are wider than the 1/24-octave bands
            np.testing.assert_allclose(np.abs(hb[fb < 0.2]), 1.0, atol=0.03)


def test_band_average():
    f = np.linspace(0.05, 40.0, 2000)
    w = 1.0 + f  # any positive weights
    fb, hb = inspection.band_average(f, np.full(f.shape, 2.0 - 1.0j), w, 0.1, 12.0)
    np.testing.assert_allclose(hb, 2.0 - 1.0j)  # a constant response stays constant
    assert fb[0] >= 0.1 and np.all(np.diff(np.log2(fb)) > 0)
    # one band by hand: sum(H w) / sum(w) at the weighted mean frequency
    h = np.exp(1j * f) * f
    fb, hb = inspection.band_average(f, h, w, 1.0, 1.0)
    sel = (f >= 2.0) & (f < 4.0)
    i = int(np.argmin(np.abs(fb - np.sum(f[sel] * w[sel]) / np.sum(w[sel]))))
    assert hb[i] == pytest.approx(np.sum(h[sel] * w[sel]) / np.sum(w[sel]))
    # several outputs at once
    _, h2 = inspection.band_average(f, np.vstack([h, 2 * h]), w, 1.0, 1.0)
    np.testing.assert_allclose(h2[1], 2 * hb)


def test_frequency_responses_reject_bad_band(qc_linear):
    with pytest.raises(ValueError, match="f_range"):
        inspection.frequency_responses(qc_linear, f_range=(5.0, 1.0))
    with pytest.raises(ValueError, match="f_range"):
        inspection.frequency_responses(qc_linear, f_range=(0.1, 600.0))  # above fs/2 = 500 Hz


def test_bode_chirp_widens_the_band_and_keeps_the_sweep_rate():
    res = type("R", (), {"case": cases.load_case("qc_linear_chirp")})()
    road = inspection.bode_chirp(res)
    own = cases.load_case("qc_linear_chirp").road
    assert road.amplitude == own["amplitude"] and road.sweep == "log"
    assert road.f_start == pytest.approx(0.1 / inspection.BODE_MARGIN)
    assert road.f_end == pytest.approx(20.0 * inspection.BODE_MARGIN)
    octaves = np.log2(road.f_end / road.f_start)
    assert road.duration / octaves == pytest.approx(own["duration"] / np.log2(200.0))


# ------------------------------------------------------------------------------------------------------
# Characteristic curves

@pytest.mark.parametrize("which", ["qc_linear", "hc_nonlinear", "hc_roll"])
def test_characteristic_curves(which, request):
    res = request.getfixturevalue(which)
    d = inspection.characteristic_curves(res)
    sp, dp = d["spring"], d["damper"]
    base = res.problem.base
    load = (0.5 if res.case.model == "half" else 1.0) * base.sprung_mass * GRAVITY
    assert sp["static_load"] == pytest.approx(load)
    for key, x in (("initial", res.start), ("optimum", res.x)):
        s0, f0 = sp["static"][key]
        assert s0 == pytest.approx(res.problem.params(x).static_travel)
        assert f0 == pytest.approx(load, rel=1e-9)
        # the plotted curve passes through the static load at the static position
        assert np.interp(s0, sp["travel"], sp["elastic"][key]) == pytest.approx(load, rel=5e-3)
        # eq. 25: scaled curve = base curve x scale factor (spring: on its own deflection axis; the
        # plotted travel axis is shifted by the re-chosen free length that keeps the ride height)
        c_spring, c_damper = x  # design variables (spring, damper)
        leg, base_leg = res.problem.params(x).leg, base.leg
        deflection = base_leg.design_deflection + sp["travel"]
        np.testing.assert_allclose(leg.spring.force_array(deflection),
                                   c_spring * base_leg.spring.force_array(deflection), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(sp["force"][key], leg.spring.force_array(leg.design_deflection + sp["travel"]),
                                   rtol=1e-12, atol=1e-9)
        if res.case.ride_height == "preserved":
            assert s0 == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(dp["force"][key], c_damper * dp["force"]["base"], rtol=1e-12, atol=1e-9)
        assert d["scales"][key] == {"spring": (c_spring, c_spring), "damper": (c_damper, c_damper)}
    # the base design carries the load at zero travel (the design ride height)
    assert np.interp(0.0, sp["travel"], sp["force"]["base"]) == pytest.approx(load, rel=5e-3)
    # range: the stop range plus the margin; damper +-1.5 m/s, force with the sign of the velocity
    assert sp["travel"][0] < -sp["rebound_clearance"] and sp["travel"][-1] > sp["bump_clearance"]
    assert dp["velocity"][0] == -1.5 and dp["velocity"][-1] == 1.5
    assert np.all(np.sign(dp["force"]["base"]) == np.sign(dp["velocity"]))
    # beyond the stops the stops add force; inside they do not
    inside = (sp["travel"] > -sp["rebound_clearance"]) & (sp["travel"] < sp["bump_clearance"])
    np.testing.assert_allclose(sp["elastic"]["initial"][inside], sp["force"]["initial"][inside])
    assert sp["elastic"]["initial"][-1] > sp["force"]["initial"][-1]
    assert sp["elastic"]["initial"][0] < sp["force"]["initial"][0]


# ------------------------------------------------------------------------------------------------------
# Convergence and time histories

def test_convergence_follows_the_optimiser_records(hc_nonlinear):
    d = inspection.convergence(hc_nonlinear)
    its = hc_nonlinear.optimisation.iterations
    assert d["k"].tolist() == [it.k for it in its]
    np.testing.assert_array_equal(d["value"], [it.value for it in its])
    np.testing.assert_array_equal(d["x"], [it.x for it in its])
    o = hc_nonlinear.optimisation
    assert tuple(d["x"][0]) in {r.start for r in o.runs} and d["x"][-1].tolist() == hc_nonlinear.x.tolist()
    assert d["evaluations"].shape == (len(o.evaluations) - o.n_global_evaluations, 2)
    assert set(d["terms"]) == {"body_acceleration", "tyre_force_change", "roll"}
    assert d["terms"]["tyre_force_change"]["unit"] == "N" and d["terms"]["roll"]["weight"] == 0.0
    np.testing.assert_array_equal(d["terms"]["roll"]["values"], [it.terms["roll"] for it in its])
    # the objective is the weighted, normalised sum of the recorded terms
    terms = d["terms"]
    total = sum(t["weight"] * t["values"] / t["scale"] for t in terms.values())
    np.testing.assert_allclose(total, d["value"], rtol=1e-12)


def test_loss_term_ratios_are_consistent_with_the_hinge(hc_roll):
    """Case 6: the re-simulated metric ratios give back the recorded hinge terms max(0, ratio - 1.1)."""
    d = inspection.convergence(hc_roll)
    for name in ("comfort_loss", "handling_loss"):
        t = d["terms"][name]
        assert t["allowance"] == 0.1
        np.testing.assert_allclose(t["values"], np.maximum(0.0, t["ratio"] - 1.1), atol=1e-12)
    assert "ratio" not in d["terms"]["roll"]


def test_time_histories(hc_roll, qc_linear):
    for res in (hc_roll, qc_linear):
        d = inspection.time_histories(res)
        names = [s["name"] for s in d["signals"]]
        half = res.case.model == "half"
        assert names[:2] == ["a_s", "a_u"] and ("phi_s" in names) == half
        assert names[2] in (("F_tyre_L", "F_tyre_R") if half else ("F_tyre",))
        assert names[3] in (("travel_L", "travel_R") if half else ("travel",))
        np.testing.assert_array_equal(d["t"], res.start_response.t)
        keep = d["t"] >= d["t_cut"]
        leg = res.problem.base.leg
        assert d["signals"][3]["limits"] == (-leg.rebound_stop.clearance, leg.bump_stop.clearance)
        assert all(s["limits"] is None for i, s in enumerate(d["signals"]) if i != 3)
        for s in d["signals"]:
            np.testing.assert_array_equal(s["initial"], res.start_response[s["name"]])
            np.testing.assert_array_equal(s["optimum"], res.optimum_response[s["name"]])
            assert s["unit"] == res.start_response.units[s["name"]]
            assert s["rms"]["optimum"] == pytest.approx(np.std(s["optimum"][keep]))
        assert d["road_frequency"] is None  # random and rough roads


def test_chirp_road_time_axis():
    res = cases.run_case(short("qc_linear_chirp", road={**cases.load_case("qc_linear_chirp").road,
                                                          "duration": 6.0, "f_end": 5.0}))
    d = inspection.time_histories(res)
    f = d["road_frequency"]
    assert f[0] == pytest.approx(0.1) and f[-1] == pytest.approx(5.0)
    assert np.all(np.diff(f) >= 0.0)


# ------------------------------------------------------------------------------------------------------
# Figures

def test_paper_figures_name_every_shipped_case():
    assert set(inspection.PAPER_FIGURES) == set(cases.paper_cases())
    assert inspection.paper_figure("qc_linear_chirp", "bode") == "quarter car Case 1, Fig. 10-11"
    assert inspection.paper_figure("hc_nonlinear", "landscape") == "half car Case 2, Fig. 28"
    assert inspection.paper_figure("qc_linear_random", "bode") is None


@pytest.mark.parametrize("which", ["qc_linear", "hc_roll"])
def test_case_figures_are_written_whole_inside_their_canvas(which, request, tmp_path, monkeypatch):
    # every figure of a case is written, in each format; and, as the figures are written with their layout
    # computed once and no tight bounding box (which used to grow the canvas round anything sticking out),
    # whatever a figure draws must lie inside its canvas: checked on the figures case_figures itself writes
    from PIL import Image

    from pipeline import plots

    res = request.getfixturevalue(which)
    land = cases.landscape(res, n=6)
    written = []
    save = plots._save

    def keep(fig, stem, formats):
        paths = save(fig, stem, formats)
        written.append((fig, paths))
        return paths

    monkeypatch.setattr(plots, "_save", keep)
    paths = plots.case_figures(res, tmp_path / "figs", landscape=land)
    kinds = ("convergence", "landscape", "characteristics", "time_histories", "bode")
    expected = {f"{res.case.name}_{k}.{ext}" for k in kinds for ext in ("png", "svg")}
    assert {p.name for p in paths} == expected
    for p in paths:
        data = p.read_bytes()
        assert len(data) > 10_000, p.name
        if p.suffix == ".png":
            assert data[:8] == b"\x89PNG\r\n\x1a\n"
        else:
            assert b"<svg" in data[:2000]
    assert len(written) == len(kinds)
    for fig, fig_paths in written:
        box = fig.get_tightbbox(fig.canvas.get_renderer())  # inches, everything drawn
        w, h = fig.get_size_inches()
        tol = 1.0 / fig.dpi
        assert box.x0 >= -tol and box.y0 >= -tol and box.x1 <= w + tol and box.y1 <= h + tol, (fig_paths, box, (w, h))
        (png,) = [p for p in fig_paths if p.suffix == ".png"]
        assert Image.open(png).size == fig.canvas.get_width_height(physical=True)  # the figure's own size
    if which == "qc_linear":
        # without a landscape there is no landscape figure; one format only. Which figures and formats are
        # written is decided by case_figures alone, whatever the model, so one of the two cases checks it
        # (drawing the four figures again for the half car would repeat the same check)
        only = plots.case_figures(res, tmp_path / "png", formats=("png",))
        assert {p.name for p in only} == {f"{res.case.name}_{k}.png" for k in kinds if k != "landscape"}


def test_figure_titles_name_the_case_and_the_paper_figure(qc_linear):
    from pipeline import plots

    fig = plots.convergence_figure(qc_linear)
    title = fig.get_suptitle()
    assert "qc_linear_random" in title and "Fig. 15-17" in title
    assert "no counterpart in the paper" in plots.bode_figure(qc_linear).get_suptitle()


def test_only_the_plotting_module_imports_matplotlib():
    code = ("import sys, lumped.study.inspection, lumped.study.cases; "
            "assert 'matplotlib' not in sys.modules; import pipeline.plots; assert 'matplotlib' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])


def test_minor_ticks_of_log_axes_are_drawn_where_and_as_matplotlib_draws_them(tmp_path):
    # the minor ticks of a log axis are replaced by two artists before the drawing (half the cost of the Bode
    # figure): the pixels must be those of matplotlib's own ticks, and axes with labelled minor ticks keep them
    from matplotlib.figure import Figure
    from PIL import Image

    from pipeline import plots

    def figure():
        fig = Figure(figsize=(6.0, 4.0), layout="constrained")
        a, b, c = fig.subplots(1, 3)
        f = np.logspace(-1.3, 1.4, 200)
        a.loglog(f, 1.0 / (1.0 + f ** 2))
        a.grid(True, which="both", color="0.8", linewidth=0.5)
        b.semilogx(f, np.sin(f))
        b.grid(True, which="minor", color="0.9")
        c.semilogy(f, 2.0 + np.sin(f))  # less than a decade: labelled minor ticks, left alone
        return fig

    light = figure()
    (path,) = plots._save(light, tmp_path / "light", ("png",))
    assert [len(ax.xaxis.get_minorticklocs()) for ax in light.axes[:2]] == [0, 0]
    assert len(light.axes[2].yaxis.get_minorticklocs()) > 0
    real = figure()
    real.set_dpi(plots.DPI)
    plots.FigureCanvasAgg(real)
    real.canvas.draw()
    ours = np.asarray(Image.open(path).convert("RGB"), dtype=int)
    theirs = np.asarray(real.canvas.buffer_rgba())[..., :3].astype(int)
    assert ours.shape == theirs.shape
    differ = np.abs(ours - theirs).max(axis=2)
    # a grid line or tick mark out of place would differ by tens of levels along its length; the drawing
    # order moves a few anti-aliased pixels where the lines cross by a few levels
    assert differ.max() <= 8 and (differ > 0).mean() < 2e-4, ((differ > 0).sum(), differ.max())


def test_figure_shortcuts_draw_the_same_pixels_and_leave_matplotlib_as_it_was(qc_linear, tmp_path, monkeypatch):
    # _save computes each axis' ticks once per state, reads the fonts from memory, answers the fonts' line
    # metrics once and writes the PNG itself: the pixels must be those of matplotlib's own path, the PNG
    # must hold the canvas as drawn, and matplotlib's font objects must be its own again afterwards (a PDF
    # needs a font's file name)
    import contextlib

    from matplotlib import font_manager
    from PIL import Image

    from pipeline import plots

    data = inspection.frequency_responses(qc_linear, bands_per_octave=plots._BANDS)
    hist = inspection.time_histories(qc_linear)
    figures = {"bode": lambda: plots.bode_figure(qc_linear, data),
               "time_histories": lambda: plots.time_histories_figure(qc_linear, hist)}
    fast = {k: plots._save(make(), tmp_path / f"fast_{k}", ("png",))[0] for k, make in figures.items()}
    assert font_manager._get_font is plots._ORIGINAL_GET_FONT and font_manager.ft2font is plots.ft2font
    font = font_manager.get_font(font_manager.fontManager._find_fonts_by_props(font_manager.FontProperties()))
    assert isinstance(font.fname, str)
    monkeypatch.setattr(plots, "_ticks_once", lambda fig: lambda: None)
    monkeypatch.setattr(plots, "_fonts_in_memory", contextlib.nullcontext)
    monkeypatch.setattr(plots, "_Canvas", plots.FigureCanvasAgg)
    monkeypatch.setattr(plots, "_gc_paused", contextlib.nullcontext)
    for kind, make in figures.items():
        fig = make()
        (path,) = plots._save(fig, tmp_path / f"plain_{kind}", ("png",))
        plain = np.asarray(Image.open(path).convert("RGB"))
        assert np.array_equal(np.asarray(Image.open(fast[kind]).convert("RGB")), plain), kind
        # the PNG is the canvas (its RGBA bytes, as matplotlib writes them; 150 dpi)
        with Image.open(path) as img:
            assert img.mode == "RGBA" and round(img.info["dpi"][0]) == plots.DPI
            assert np.array_equal(np.asarray(img), np.asarray(fig.canvas.buffer_rgba()))


def test_glyphs_drawn_again_from_their_bitmaps_are_the_pixels_matplotlib_draws(tmp_path):
    # the renderer keeps each glyph's bitmap by font, size, transform and position within the pixel: text
    # at any angle, mathtext (glyphs and rule boxes), unantialiased text, drawn once and again from the
    # kept bitmaps, must give matplotlib's own pixels
    from matplotlib.figure import Figure
    from PIL import Image

    from pipeline import plots

    def figure(shift):
        fig = Figure(figsize=(4.0, 3.0))
        ax = fig.add_subplot()
        ax.plot([0.0, 1.0], [0.0, 1.0])
        for k, angle in enumerate((0.0, 90.0, 33.3, -120.0)):
            ax.text(0.1 + 0.2 * k + shift, 0.5 + shift, f"{angle:g} deg: 0123456789", rotation=angle, fontsize=7 + k)
        ax.text(0.5 + shift, 0.2, r"$\frac{a_w}{\sqrt{x^2}}$ [m/s²]", fontsize=11)
        ax.text(0.2, 0.8 + shift, "no antialiasing 0123", antialiased=False)
        ax.set_ylabel("rotated label (Wk) [m/s²]")
        return fig

    for shift in (0.0, 0.0, 0.013):  # the second from the kept bitmaps alone, the third at other positions
        (path,) = plots._save(figure(shift), tmp_path / f"fast_{shift}", ("png",))
        real = figure(shift)
        real.set_dpi(plots.DPI)
        plots.FigureCanvasAgg(real)
        real.canvas.draw()
        ours = np.asarray(Image.open(path))
        assert np.array_equal(ours, np.asarray(real.canvas.buffer_rgba())), shift
    assert plots._GLYPHS or "_draw_text_glyphs_and_boxes" not in vars(plots._Renderer)


def test_png_of_a_transparent_figure_keeps_its_alpha(tmp_path):
    from matplotlib.figure import Figure
    from PIL import Image

    from pipeline import plots

    fig = Figure(figsize=(2.0, 1.5), facecolor=(1.0, 1.0, 1.0, 0.0))
    fig.add_subplot().plot([0.0, 1.0], [1.0, 0.0])
    (path,) = plots._save(fig, tmp_path / "clear", ("png",))
    with Image.open(path) as img:
        assert img.mode == "RGBA"
        assert np.array_equal(np.asarray(img), np.asarray(fig.canvas.buffer_rgba()))
