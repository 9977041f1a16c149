"""Data behind the inspection figures of an optimisation case (paper Fig. 7-34), as plain labelled data.

No plotting here (``pipeline.plots`` draws these); every array is in SI units (m, m/s, m/s^2, N, rad,
Hz) and every dict says the unit of what it holds. The functions take a :class:`lumped.study.cases.CaseResult`:

* :func:`convergence` -- objective, design-variable and term histories over the recorded iterations
  (paper Fig. 7-9, 15-20, 21-23, 25-27, 31-33); for the comfort/handling-loss terms of eq. 31-33 also
  the ratio of the metric to the previous optimum's (the hinge term itself is zero inside the allowance,
  which hides how close to the allowance the optimiser sits);
* :func:`characteristic_curves` -- initial and optimised spring force vs suspension travel and damper
  force vs velocity, from the characteristic objects the simulation used (paper Fig. 21, 29, 30);
* :func:`frequency_responses` -- Bode data of the initial and optimised designs, estimated from a chirp
  simulation of the model (linear or nonlinear) with :func:`lumped.evaluation.frf.sweep_frf`, plus the analytic
  response of linear designs (paper Fig. 10-11);
* :func:`time_histories` -- initial vs optimised body and wheel acceleration, tyre force and (half car)
  roll on the case's road (paper Fig. 12-13, 34).

:data:`PAPER_FIGURES` maps each shipped case and figure kind to the paper's figure numbers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from lumped.errors import SimulationError
from lumped.evaluation import frf
from lumped.excitation import ChirpRoad, inputs, road_from_dict
from lumped.models import half_car, quarter_car
from lumped.study import objectives
from lumped.study.objectives import UNITS as TERM_UNITS

# Paper figure numbers per case (file name stem) and figure kind. The paper numbers two figures "21"
# (quarter-car Case 3 damper curves, and half-car Case 1 objective), so each entry also names the case.
PAPER_FIGURES: dict[str, dict[str, str]] = {
    "qc_linear_chirp": {"convergence": "quarter car Case 1, Fig. 7-9", "bode": "quarter car Case 1, Fig. 10-11",
                        "time_histories": "quarter car Case 1, Fig. 12-13"},
    "qc_linear_random": {"convergence": "quarter car Case 2, Fig. 15-17"},
    "qc_nonlinear_damper": {"convergence": "quarter car Case 3, Fig. 18-20",
                            "characteristics": "quarter car Case 3, Fig. 21"},
    "hc_linear": {"convergence": "half car Case 1, Fig. 21-23", "landscape": "half car Case 1, Fig. 24"},
    "hc_nonlinear": {"convergence": "half car Case 2, Fig. 25-27", "landscape": "half car Case 2, Fig. 28",
                     "characteristics": "half car Case 2, Fig. 29-30"},
    "hc_roll": {"convergence": "half car Case 3, Fig. 31-33", "time_histories": "half car Case 3, Fig. 34"},
}

TERM_LABELS = {
    "body_acceleration": "Wk-weighted r.m.s. body acceleration",
    "tyre_acceleration_deviation": "wheel acceleration deviation from the reference",
    "tyre_force_change": "tyre force change (max - min)",
    "roll": "r.m.s. body roll angle",
    "comfort_loss": "comfort loss",
    "handling_loss": "handling loss",
    "max_acceleration_penalty": "max body acceleration + travel penalty",
    "score": "1 - normalised score",
    "combined_index": "combined heave/roll index",
    "acceleration_ratio": "body acceleration ratio to reference",
    "tyre_force_ratio": "dynamic tyre force ratio to reference",
    "rms_body_acceleration": "r.m.s. body acceleration (unweighted)",
    "rms_dynamic_tyre_load": "r.m.s. dynamic tyre load",
    "rms_suspension_travel": "r.m.s. suspension travel",
}

# default chirp for Bode diagrams of cases on other roads: the paper's Case 1 road (5 mm, log sweep)
DEFAULT_CHIRP = {"amplitude": 0.005, "duration": 40.0, "sweep": "log", "taper": 1.0}
BODE_MARGIN = 2.0 ** 0.5  # the Bode chirp sweeps half an octave beyond the band shown at each end


def paper_figure(case_name: str, kind: str) -> str | None:
    """The paper figure(s) that a figure ``kind`` of case ``case_name`` reproduces, or None."""
    return PAPER_FIGURES.get(case_name, {}).get(kind)


def _require_problem(result):
    if result.problem is None:
        raise ValueError("this CaseResult has no problem attached (it was not produced by run_case in this "
                         "process); the inspection data needs the model")
    return result.problem


# ------------------------------------------------------------------------------------------------------
# Convergence histories

def convergence(result) -> dict:
    """Histories over the recorded iterations of ``result.optimisation`` (the local run that returned the
    optimum; its iteration 0 is the case's start or the global-stage point it started from).

    Returns a dict with
    ``k`` (iteration numbers, 0 = the run's start), ``value`` (objective I [-], normalised as the case
    says), ``x`` (n_iterations, n_variables) design variables (eq. 25 scale factors [-]), ``variables``,
    ``lower``/``upper`` bounds, ``n_evaluations`` per iteration (cumulative), ``evaluations`` (the design
    vectors the local runs evaluated, (n, n_variables); the global stage's grid is not repeated here),
    ``method``, ``success``, ``message`` and ``terms``: {name: {"values" (raw term per iteration, unit
    "unit"), "weight", "scale" (normaliser N_i), "label"}}. Comfort/handling-loss terms also carry
    ``ratio``: the current metric over the previous optimum's metric [-] per iteration (re-simulated),
    and ``allowance`` (0.1 for 10 %).
    """
    opt = result.optimisation
    its = opt.iterations
    case = result.case
    out = {
        "k": np.array([it.k for it in its], dtype=int),
        "value": np.array([it.value for it in its]),
        "x": np.array([it.x for it in its], dtype=float).reshape(len(its), len(case.design)),
        "variables": case.design.names,
        "lower": case.design.lower,
        "upper": case.design.upper,
        "n_evaluations": np.array([it.n_evaluations for it in its], dtype=int),
        "evaluations": np.array([e.x for e in opt.local_evaluations], dtype=float).reshape(-1, len(case.design)),
        "method": opt.method,
        "success": opt.success,
        "message": opt.message,
        "terms": {},
    }
    loss_terms = [t for t in case.terms if t.name in ("comfort_loss", "handling_loss")]
    ratios = {}
    if loss_terms and result.context is not None and result.context.previous:
        problem = _require_problem(result)
        responses = problem.simulate_batch([np.array(it.x) for it in its])
        for t in loss_terms:
            base = "body_acceleration" if t.name == "comfort_loss" else "tyre_force_change"
            metric = objectives.body_acceleration if base == "body_acceleration" else objectives.tyre_force_change
            ref = result.context.previous[base]
            ratios[t.name] = np.array([metric(r, case.transient_cut) / ref if not isinstance(r, SimulationError)
                                       else math.nan for r in responses])
    for t in case.terms:
        entry = {"values": np.array([it.terms.get(t.name, math.nan) for it in its]),
                 "unit": TERM_UNITS.get(t.name, "-"), "weight": t.weight,
                 "scale": result.normalisers.get(t.name, 1.0), "label": TERM_LABELS.get(t.name, t.name)}
        if t.name in ratios:
            entry["ratio"] = ratios[t.name]
            entry["allowance"] = float(t.options.get("allowance", 0.1))
        out["terms"][t.name] = entry
    return out


# ------------------------------------------------------------------------------------------------------
# Characteristic curves

def _static_load(p) -> float:
    """Static load carried by one leg [N]: the corner's sprung weight (quarter car) or half the axle's
    sprung weight per side (half car)."""
    if isinstance(p, half_car.HalfCarParams):
        return 0.5 * p.sprung_mass * p.gravity
    return p.sprung_mass * p.gravity


def characteristic_curves(result, n: int = 241, velocity_limit: float = 1.5, travel_margin: float = 0.02) -> dict:
    """Initial, optimised and base (unscaled) spring and damper characteristics of ``result``'s case.

    Computed from the same characteristic objects the simulation used, ``problem.params(x).leg``.

    Returns a dict with

    ``spring``: ``travel`` [m] suspension travel from the design ride height (compression/bump
    positive; the base design's static position is 0), from ``travel_margin`` [m] below the rebound
    stop to ``travel_margin`` above the bump stop; ``force`` {"initial", "optimum", "base"} spring force
    alone [N]; ``elastic`` {...} spring plus bump/rebound stops [N]; ``static`` {"initial": (travel [m],
    force [N]), "optimum": ...} the static equilibrium of each design; ``static_load`` [N] the load one
    leg carries; ``bump_clearance`` and ``rebound_clearance`` [m]; ``per`` ("corner" or "side").

    ``damper``: ``velocity`` [m/s] (compression positive) over +-``velocity_limit``; ``force`` {"initial",
    "optimum", "base"} [N]; ``fitted_range`` (v_min, v_max) [m/s] of the data behind a fitted
    (nonlinear) damper, None for a linear one.

    ``scales``: {"initial": {"spring": (compression, extension), "damper": (...)}, "optimum": ...} the
    eq. 25 factors; ``variants``: {"spring": "linear"|"nonlinear", "damper": ...}.

    ``result``: a case result with its problem; ``n``: points of each curve.
    """
    problem = _require_problem(result)
    designs = {"initial": problem.params(result.start), "optimum": problem.params(result.x),
               "base": problem.base}
    leg0 = problem.base.leg
    bump, rebound = leg0.bump_stop.clearance, leg0.rebound_stop.clearance
    travel = np.linspace(-rebound - travel_margin, bump + travel_margin, n)
    velocity = np.linspace(-velocity_limit, velocity_limit, n)
    spring, elastic, damper, static, scales = {}, {}, {}, {}, {}
    for key, p in designs.items():
        leg = p.leg
        spring[key] = leg.spring.force_array(leg.design_deflection + travel)
        elastic[key] = np.array([leg.elastic_force(s) for s in travel])
        damper[key] = leg.damper.force_array(velocity)
        if key != "base":
            s0 = p.static_travel
            static[key] = (float(s0), float(leg.elastic_force(s0)))
            scales[key] = {"spring": (leg.spring.scale_compression, leg.spring.scale_extension),
                           "damper": (leg.damper.scale_compression, leg.damper.scale_extension)}
    d = leg0.damper
    fitted = (float(d.v_min), float(d.v_max)) if hasattr(d, "v_min") else None
    return {
        "spring": {"travel": travel, "force": spring, "elastic": elastic, "static": static,
                   "static_load": _static_load(problem.base), "bump_clearance": bump,
                   "rebound_clearance": rebound, "per": "side" if result.case.model == "half" else "corner"},
        "damper": {"velocity": velocity, "force": damper, "fitted_range": fitted},
        "scales": scales,
        "variants": {"spring": result.case.spring, "damper": result.case.damper},
        "units": {"travel": "m", "velocity": "m/s", "force": "N"},
    }


# ------------------------------------------------------------------------------------------------------
# Frequency responses

def bode_chirp(result, f_range: tuple[float, float] = (0.1, 20.0), amplitude: float | None = None,
               duration: float | None = None, margin: float = BODE_MARGIN) -> ChirpRoad:
    """The chirp road used for the Bode data.

    Its law (amplitude [m], sweep, amplitude law, taper) is the case's own chirp when the case's road is
    one, otherwise :data:`DEFAULT_CHIRP`; the design speed is the case's speed [m/s]. The sweep covers
    ``f_range`` [Hz] widened by the factor ``margin`` [-] at both ends, so that the raised-cosine tapers
    (where the input has little energy) fall outside the band shown, and its duration is stretched to
    keep the case's sweep rate (``duration`` [s] is the duration over ``f_range`` itself; default the
    case's chirp duration or 40 s). ``amplitude`` [m] overrides the amplitude.

    ``result``: the case result whose case and design speed set the chirp.
    """
    case = result.case
    spec = dict(DEFAULT_CHIRP)
    if case.road.get("type") == "chirp":
        own = road_from_dict(case.road)
        spec = {"amplitude": own.amplitude, "duration": own.duration, "sweep": own.sweep, "taper": own.taper,
                "amplitude_law": own.amplitude_law, "f_ref": own.f_ref}
    if amplitude is not None:
        spec["amplitude"] = amplitude
    if duration is not None:
        spec["duration"] = duration
    if not margin >= 1.0:
        raise ValueError(f"margin must be >= 1, got {margin!r}")
    f0, f1 = f_range
    g0, g1 = f0 / margin, f1 * margin
    stretch = math.log(g1 / g0) / math.log(f1 / f0) if spec["sweep"] == "log" else (g1 - g0) / (f1 - f0)
    spec["duration"] *= stretch
    return ChirpRoad(spec.pop("amplitude"), g0, g1, speed=case.speed, name="bode_chirp", **spec)


def _channels(model: str) -> list[dict]:
    if model == "quarter":
        return [{"name": "body", "output": "z_s", "input": "z_r", "unit": "m/m",
                 "label": "body displacement / road displacement"},
                {"name": "wheel", "output": "z_u", "input": "z_r", "unit": "m/m",
                 "label": "wheel displacement / road displacement"}]
    return [{"name": "body", "output": "z_s", "input": "z_r (both wheels in phase)", "unit": "m/m",
             "label": "body bounce / road displacement (in phase)"},
            {"name": "wheel", "output": "z_u", "input": "z_r (both wheels in phase)", "unit": "m/m",
             "label": "axle bounce / road displacement (in phase)"},
            {"name": "roll", "output": "phi_s", "input": "phi_r = (z_rL - z_rR) / (2 y_t) (antiphase)",
             "unit": "rad/rad", "label": "body roll / road roll angle (antiphase)"}]


def _negated(ti: inputs.TrackInput) -> inputs.TrackInput:
    return inputs.TrackInput(dt=ti.dt, z=-ti.z, zd=-ti.zd)


def _odd_frf(run, u: np.ndarray, y_plus: np.ndarray, fs: float, power: dict):
    """sweep_frf of the odd part (y(+u) - y(-u)) / 2 of the response: even-order distortion (the mean
    shift an asymmetric damper pumps up, its even harmonics) cancels; a linear response is unchanged.
    Returns f [Hz], H and the input's energy spectrum |U(f)|^2 (the weights for band averaging), which
    ``power`` keeps by input so that the other design's estimate on the same road reuses it."""
    y_minus = run()
    est = frf.sweep_frf(u, 0.5 * (y_plus - y_minus), fs)
    key = (u.size, u.tobytes())
    if key not in power:
        power[key] = np.abs(np.fft.rfft(u)) ** 2
    return est.f, est.H, power[key]


def band_average(f: np.ndarray, h: np.ndarray, weight: np.ndarray, f_min: float,
                 bands_per_octave: float = 24.0) -> tuple[np.ndarray, np.ndarray]:
    """Average a frequency response over fractional-octave bands (edges f_min 2^(k / bands_per_octave)):
    H_b = sum(H |U|^2) / sum(|U|^2), which is sum(Y conj(U)) / sum(|U|^2), the band's least-squares
    gain, at the weighted mean frequency. Bands without a bin are dropped, so below the frequency where
    bins are wider than the bands the bins come through unchanged. Returns (f_b [Hz], H_b).

    ``f``: frequencies of the bins [Hz]; ``h``: the response at the bins (complex, ``(..., f.size)``) [output
    unit per input unit]; ``weight``: the input energy |U|^2 per bin [any unit, only ratios count]; ``f_min``:
    lowest band edge [Hz]; ``bands_per_octave``: bands per octave [-].
    """
    keep = (f >= f_min) & (weight > 0.0)
    f, h, w = f[keep], h[..., keep], weight[keep]
    band = np.floor(bands_per_octave * np.log2(f / f_min)).astype(np.int64)
    _, idx = np.unique(band, return_inverse=True)
    wsum = np.bincount(idx, weights=w)
    fb = np.bincount(idx, weights=w * f) / wsum
    flat = h.reshape(-1, f.size)
    hb = np.array([(np.bincount(idx, weights=w * row.real) + 1j * np.bincount(idx, weights=w * row.imag)) / wsum
                   for row in flat])
    return fb, hb.reshape(h.shape[:-1] + fb.shape)


def _chirp_tracks(model: str, road_phase: ChirpRoad, road_anti: ChirpRoad, t_total: float, dt: float,
                  speed: float) -> dict:
    """The chirp's track inputs (the same for every design): "phase" (the left track, under both wheels of
    the half car) and, for the half car, "anti" (left and right tracks in antiphase)."""
    tracks = {"phase": inputs.from_road(road_phase, speed, t_total, dt, "left")}
    if model != "quarter":
        tracks["anti"] = (inputs.from_road(road_anti, speed, t_total, dt, "left"),
                          inputs.from_road(road_anti, speed, t_total, dt, "right"))
    return tracks


def _estimate(problem, p, tracks: dict, power: dict):
    """Chirp estimates of one design on the ``tracks`` of :func:`_chirp_tracks` (``power``: the input
    spectra already computed, by input): ({channel: complex H}, {channel: |U|^2}, f [Hz], the +u
    responses)."""
    if problem.case.model == "quarter":
        ti = tracks["phase"]
        r = quarter_car.simulate(p, ti)

        def minus():
            rm = quarter_car.simulate(p, _negated(ti))
            return np.vstack([rm["z_s"], rm["z_u"]])

        f, h, pw = _odd_frf(minus, r["z_r"], np.vstack([r["z_s"], r["z_u"]]), r.fs, power)
        return {"body": h[0], "wheel": h[1]}, {"body": pw, "wheel": pw}, f, (r,)
    left = tracks["phase"]
    r_phase = half_car.simulate(p, left, left)

    def minus_phase():
        rm = half_car.simulate(p, _negated(left), _negated(left))
        return np.vstack([rm["z_s"], rm["z_u"]])

    f, h, pw = _odd_frf(minus_phase, r_phase["z_rL"], np.vstack([r_phase["z_s"], r_phase["z_u"]]), r_phase.fs,
                        power)
    left_a, right_a = tracks["anti"]
    r_anti = half_car.simulate(p, left_a, right_a)

    def minus_anti():
        return half_car.simulate(p, _negated(left_a), _negated(right_a))["phi_s"]

    phi_r = (r_anti["z_rL"] - r_anti["z_rR"]) / (2.0 * p.tyre_half_track)
    _, h_roll, pw_roll = _odd_frf(minus_anti, phi_r, r_anti["phi_s"], r_anti.fs, power)
    return ({"body": h[0], "wheel": h[1], "roll": h_roll}, {"body": pw, "wheel": pw, "roll": pw_roll},
            f, (r_phase, r_anti))


def _analytic(model: str, p, f: np.ndarray) -> dict[str, np.ndarray]:
    if model == "quarter":
        ss = quarter_car.state_space(p)
        rates = {"z_r": "zd_r"}
        return {"body": ss.road_response(f, "z_s", {"z_r": 1.0}, rates),
                "wheel": ss.road_response(f, "z_u", {"z_r": 1.0}, rates)}
    ss = half_car.state_space(p)
    rates = {"z_rL": "zd_rL", "z_rR": "zd_rR"}
    both = {"z_rL": 1.0, "z_rR": 1.0}
    yt = p.tyre_half_track
    return {"body": ss.road_response(f, "z_s", both, rates), "wheel": ss.road_response(f, "z_u", both, rates),
            "roll": ss.road_response(f, "phi_s", {"z_rL": yt, "z_rR": -yt}, rates)}


def _regime_events(model: str, p, responses, names) -> list[str]:
    """What took the chirp runs out of the linear regime (stop contact, tyre lift-off), per run."""
    leg = p.leg
    events = []
    for r, run in zip(responses, names):
        travels = [r["travel"]] if model == "quarter" else [r["travel_L"], r["travel_R"]]
        forces = [r["F_tyre"]] if model == "quarter" else [r["F_tyre_L"], r["F_tyre_R"]]
        if any(s.max() > leg.bump_stop.clearance for s in travels):
            events.append(f"bump stop contact ({run})")
        if any(s.min() < -leg.rebound_stop.clearance for s in travels):
            events.append(f"rebound stop contact ({run})")
        if p.tyre_liftoff and any(f.min() <= 0.0 for f in forces):
            events.append(f"tyre lift-off ({run})")
    return events


def frequency_responses(result, f_range: tuple[float, float] = (0.1, 20.0), amplitude: float | None = None,
                        duration: float | None = None, runout: float = 5.0, bands_per_octave: float = 24.0) -> dict:
    """Bode data of the initial and the optimised design (paper Fig. 10-11).

    Each design is simulated with the case's model (linear or nonlinear, the case's time step and speed)
    over the chirp road of :func:`bode_chirp` followed by ``runout`` [s] of flat road so the response
    decays, once with the road and once with the road inverted; :func:`lumped.evaluation.frf.sweep_frf` of the
    odd part of the response, (y(+u) - y(-u)) / 2, over the complete record gives the estimate. For a
    linear model that is exact (the odd part is the response); for a nonlinear one it is the best linear
    approximation at this amplitude with the even-order distortion removed (an asymmetric damper pumps
    the body's mean position down as the sweep passes the wheel-hop frequency, which would otherwise
    swamp the low-frequency bins).

    Quarter car: body z_s/z_r and wheel z_u/z_r. Half car: body bounce z_s/z_r and axle bounce z_u/z_r
    with the same chirp under both wheels, and body roll phi_s/phi_r with the chirp in antiphase (right =
    -left), phi_r = (z_rL - z_rR) / (2 y_t) the road roll angle [rad] over the tyre half-track y_t, so
    every response is 1 at 0 Hz.

    Returns a dict with

    * ``f`` [Hz]: the FFT bins inside ``f_range``; ``estimate`` {"initial"|"optimum": {channel: complex
      H at f}};
    * ``smoothed``: {"f": {design: band frequencies [Hz]}, design: {channel: H}}, the estimate averaged
      over 1/``bands_per_octave``-octave bands weighted by the input energy (:func:`band_average`);
      the remaining odd-order distortion of a nonlinear design shows as bin-to-bin ripple in
      ``estimate``, which this averages out;
    * ``analytic`` {design: {channel: complex H at f} or None} from ``state_space`` (linear designs);
      ``max_relative_error`` {design: {channel: max |H_est - H_an| / |H_an|}} where it exists;
    * ``linear`` {design: bool} (linear characteristics); ``regime_events`` {design: [str]} (stop
      contact or tyre lift-off during the chirp runs: the analytic response is only the model's
      response without them); ``linear_regime`` {design: bool} (no such event);
    * ``channels`` (list of {"name", "output", "input", "unit", "label"}) and ``road`` (the chirp:
      amplitude [m], f_start, f_end [Hz], duration [s], speed [m/s], sweep, amplitude_law, runout [s],
      band [Hz] = f_range).

    ``result``: a case result with its problem; ``f_range``: the band shown (f_min, f_max) [Hz]; ``amplitude``:
    chirp amplitude [m] (None: the case's or the default chirp's, see :func:`bode_chirp`); ``duration``: chirp
    duration [s] over ``f_range`` (None: as in :func:`bode_chirp`).
    """
    problem = _require_problem(result)
    case = result.case
    if not (0.0 < f_range[0] < f_range[1] < 0.5 / case.dt):
        raise ValueError(f"f_range must satisfy 0 < f_min < f_max < fs/2 = {0.5 / case.dt:g} Hz, got {f_range}")
    if not (math.isfinite(runout) and runout >= 0.0):
        raise ValueError(f"runout must be >= 0 s, got {runout!r}")
    road = bode_chirp(result, f_range, amplitude, duration)
    road_anti = dataclasses.replace(road, side="antiphase")
    t_total = road.duration + runout
    runs = ("chirp",) if case.model == "quarter" else ("in phase", "antiphase")
    estimate, smoothed, analytic, linear, events, errors = {}, {"f": {}}, {}, {}, {}, {}
    f_band = None
    tracks, spectra = _chirp_tracks(case.model, road, road_anti, t_total, case.dt, case.speed), {}
    for key, x in (("initial", result.start), ("optimum", result.x)):
        p = problem.params(x)
        h, power, f, responses = _estimate(problem, p, tracks, spectra)
        band = (f >= f_range[0]) & (f <= f_range[1])
        f_band = f[band]
        estimate[key] = {name: hk[band] for name, hk in h.items()}
        smoothed[key] = {}
        for name in h:
            fb, hb = band_average(f_band, estimate[key][name], power[name][band], f_range[0], bands_per_octave)
            smoothed["f"][key] = fb
            smoothed[key][name] = hb
        linear[key] = bool(p.is_linear)
        events[key] = _regime_events(case.model, p, responses, runs)
        if p.is_linear:
            analytic[key] = _analytic(case.model, p, f_band)
            errors[key] = {name: float(np.max(np.abs(estimate[key][name] - a) / np.abs(a)))
                           for name, a in analytic[key].items()}
        else:
            analytic[key] = None
    return {
        "f": f_band, "channels": _channels(case.model), "estimate": estimate, "smoothed": smoothed,
        "analytic": analytic, "linear": linear, "regime_events": events,
        "linear_regime": {k: not v for k, v in events.items()}, "max_relative_error": errors,
        "road": {"amplitude": road.amplitude, "f_start": road.f_start, "f_end": road.f_end,
                 "duration": road.duration, "speed": case.speed, "sweep": road.sweep,
                 "amplitude_law": road.amplitude_law, "runout": runout, "band": tuple(f_range)},
    }


# ------------------------------------------------------------------------------------------------------
# Time histories

def _chirp_frequency(problem, t: np.ndarray) -> np.ndarray | None:
    """Instantaneous road frequency [Hz] seen by the wheel at times t [s] on a chirp road, else None."""
    road = problem.road
    if not isinstance(road, ChirpRoad):
        return None
    ratio = problem.case.speed / road.speed  # the road's frequencies scale with the driven speed
    return road.frequency(np.clip(t * ratio, 0.0, road.duration)) * ratio


def time_histories(result) -> dict:
    """Initial vs optimised responses on the case's road (the runs the optimiser evaluated).

    Returns a dict with ``t`` [s], ``t_cut`` [s] (the transient cut: the objective ignores t < t_cut),
    ``road`` (the road's name), ``road_frequency`` (instantaneous frequency [Hz] at each t for a chirp
    road, else None) and ``signals``: a list of {"name", "label", "unit", "initial", "optimum",
    "rms": {"initial", "optimum"} (r.m.s. of the deviation from the mean after the cut, signal unit),
    "limits" (None, or the (rebound, bump) stop positions in the signal's unit)}:
    body acceleration a_s [m/s^2], wheel/axle acceleration a_u [m/s^2], tyre force [N], suspension travel
    from the design ride height [m] with the stop positions (the optimum of several cases sits where the
    bump stop starts to engage), and for the half car the body roll angle phi_s [rad]. For the half car
    the tyre force is that of the wheel with the larger force range in the initial run and the travel
    that of the side that comes closer to a stop in the optimised run.

    ``result``: a case result holding its start and optimum responses.
    """
    problem = _require_problem(result)
    r0, r1 = result.start_response, result.optimum_response
    if r0 is None or r1 is None:
        raise ValueError("this CaseResult holds no start/optimum responses")
    half = result.case.model == "half"
    t_cut = result.case.transient_cut
    keep = r0.t >= r0.t[0] + t_cut - 1e-9
    leg = problem.base.leg
    bump, rebound = leg.bump_stop.clearance, leg.rebound_stop.clearance

    def margin(name):  # smallest distance to a stop after the cut [m]
        s = r1[name][keep]
        return min(bump - s.max(), s.min() + rebound)

    specs = [("a_s", "body acceleration"), ("a_u", "axle bounce acceleration" if half else "wheel acceleration")]
    if half:
        wheel = max(("F_tyre_L", "F_tyre_R"), key=lambda k: np.ptp(r0[k][keep]))
        travel = min(("travel_L", "travel_R"), key=margin)
        specs += [(wheel, f"{'left' if wheel.endswith('L') else 'right'} tyre force"),
                  (travel, f"{'left' if travel.endswith('L') else 'right'} suspension travel"),
                  ("phi_s", "body roll angle")]
    else:
        specs += [("F_tyre", "tyre force"), ("travel", "suspension travel")]

    def rms(s):
        s = s[keep]
        return float(np.sqrt(np.mean((s - s.mean()) ** 2)))

    signals = []
    for name, label in specs:
        a, b = np.asarray(r0[name]), np.asarray(r1[name])
        signals.append({"name": name, "label": label, "unit": r0.units[name], "initial": a, "optimum": b,
                        "rms": {"initial": rms(a), "optimum": rms(b)},
                        "limits": (-rebound, bump) if name.startswith("travel") else None})
    return {"t": np.asarray(r0.t), "t_cut": t_cut, "road": getattr(problem.road, "name", result.case.road["type"]),
            "road_frequency": _chirp_frequency(problem, np.asarray(r0.t)), "signals": signals}
