"""Cross-fidelity ride comparison: the lumped prediction (front quarter car, rear half car) and the full-car
measurement of each suspension set, on the same road at the same speed, in each load state.

The optimisation ranks suspension sets on the lumped models; a vehicle engineer's first question is whether
the full van ranks them the same way. :func:`compare_ride` runs every set on both fidelities and reports,
per load state, each fidelity's metric, its change against the first set (the initial one), whether the
two rankings of the sets agree, and -- where they do not -- the physical causes with their numbers: pitch
coupling (the sprung body's dynamic index k_y^2 / (a b), 1 when front and rear decouple), wheelbase
filtering (a symmetric road's front and rear inputs cancel in bounce at f = (k + 1/2) v / l), the seat's
position between the axle lines (the lumped models' seat is a rigid beam between them, :func:`lumped_seat`),
tyre enveloping (the full car's rays average over one mean contact
length, the lumped models over each axle's own), and at the rear the roll coupling the half car omits: the
body is rolled by both axles, and the axle rolls about a roll centre above the road, so the tyres' lateral
forces resist its roll (:func:`fullcar_bullet.ride.rear_axle_roll_response`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from fullcar_bullet.manoeuvres import load_manoeuvre
from fullcar_bullet.ride import lumped_frfs, ride_frfs
from fullcar_bullet.runner import ride_road, ride_stretch, run_manoeuvre
from lumped.evaluation.ride_metrics import ride_metrics
from lumped.excitation import inputs
from lumped.models import half_car, quarter_car
from lumped.vehicle.description import Vehicle, load_vehicle

# compared metrics: name -> (lumped model, lumped key, full-car keys (worst of them), unit)
METRICS = {
    "front_body_acceleration": ("quarter", "a_w", ("a_w_front_left",), "m/s^2"),
    "rear_body_acceleration": ("half", "a_w", ("a_w_rear_axle",), "m/s^2"),
    "front_tyre_force_change": ("quarter", "tyre_force_change", ("tfc_FL",), "N"),
    "rear_tyre_force_change": ("half", "tyre_force_change", ("tfc_RL", "tfc_RR"), "N"),
    "front_dynamic_load_coefficient": ("quarter", "dynamic_load_coefficient", ("dlc_FL",), "-"),
    "rear_dynamic_load_coefficient": ("half", "dynamic_load_coefficient", ("dlc_RL", "dlc_RR"), "-"),
    "seat_vertical_acceleration": ("seat", "a_w", ("seat_a_wz",), "m/s^2"),
}
SEAT_KEYS = ("seat_a_wz", "seat_a_wx", "seat_a_wy", "seat_a_v", "seat_vdv_total", "seat_comfort")
LUMPED_DT = 1e-3  # s, the lumped cases' step
# what compare_ride reads of a full-car ride record beside its summary, times, body poses and the header's
# sample interval and manoeuvre: the signals of ride_frfs
RIDE_SIGNALS = ("x", "roll")


def lumped_inputs(vehicle: Vehicle, road, speed: float, duration: float) -> tuple:
    """The road inputs of :func:`lumped_ride`: the left track under the front axle, the left and the right
    track under the rear axle, of ``road`` at ``speed`` [m/s] for ``duration`` [s], enveloped over each
    axle's static contact length of ``vehicle`` (in its load state) as the cases do. They depend on the
    load state, not on the suspension set, so a comparison computes them once per load state.
    """
    ef, er = vehicle.tyre_contact_length("front"), vehicle.tyre_contact_length("rear")
    return (inputs.from_road(road, speed, duration, LUMPED_DT, "left", envelope_length=ef),
            inputs.from_road(road, speed, duration, LUMPED_DT, "left", envelope_length=er),
            inputs.from_road(road, speed, duration, LUMPED_DT, "right", envelope_length=er))


def lumped_ride(vehicle: Vehicle, suspension, road, speed: float, duration: float, t_cut: float,
                metrics: bool = True, road_inputs: tuple | None = None):
    """The front quarter car (left track) and the rear half car of ``vehicle`` (in its load state) with the
    legs of ``suspension`` on ``road`` at ``speed`` [m/s] for ``duration`` [s], roads enveloped over each
    axle's static contact length as the cases do: (quarter-car response, half-car response, their
    :class:`~lumped.evaluation.ride_metrics.RideMetrics` after ``t_cut`` [s], or None without
    ``metrics``). ``road_inputs``: :func:`lumped_inputs` of the same vehicle, road, speed and duration,
    when made already (None: made here)."""
    qp = dataclasses.replace(quarter_car.QuarterCarParams.from_vehicle(vehicle), leg=suspension.front_leg(vehicle))
    hp = dataclasses.replace(half_car.HalfCarParams.from_vehicle(vehicle), leg=suspension.rear_leg(vehicle))
    front, rear_left, rear_right = road_inputs or lumped_inputs(vehicle, road, speed, duration)
    q = quarter_car.simulate(qp, front)
    h = half_car.simulate(hp, rear_left, rear_right)
    return q, h, (ride_metrics(q, t_cut), ride_metrics(h, t_cut)) if metrics else None


def lumped_seat(q, h, fraction: float, delay: float, t_cut: float) -> float:
    """Wk r.m.s. [m/s^2] the lumped models predict at a seat ``fraction`` [-] of the wheelbase behind the front
    axle: the body as a rigid beam between the quarter car's body ``q`` and the half car's ``h`` (both on the
    road from t = 0), a_seat(t) = (1 - fraction) a_qc(t) + fraction a_hc(t - delay), the half car delayed by
    the wheelbase time ``delay`` = l / v [s] (the rear axle crosses each point of the road that much later);
    evaluated from ``t_cut`` [s] plus the seat's own delay on. This is what two independent axle models say
    about the seat when the body's dynamic index is 1 (front and rear decoupled)."""
    from lumped.evaluation import iso2631

    dt = float(q.t[1] - q.t[0])
    n = int(round(delay / dt))
    a = (1.0 - fraction) * q["a_s"][n:] + fraction * h["a_s"][: h["a_s"].size - n]
    return iso2631.weighted_rms(a, 1.0 / dt, "Wk", t_cut=max(0.0, t_cut + fraction * delay - n * dt))


def physical_causes(vehicle: Vehicle, speed: float, seat_x: float) -> dict:
    """The numbers behind the causes the comparison names, for ``vehicle`` in its load state at ``speed``
    [m/s] with the seat ``seat_x`` [m] behind the front axle: dynamic index [-], wheelbase-filter
    frequencies [Hz] below 20 Hz, the seat's fraction of the wheelbase [-] and lateral place [m], the contact
    lengths [m], the rear roll centre's height [m]."""
    from fullcar_bullet.model import VanGeometry

    geo = VanGeometry.from_vehicle(vehicle)
    l = vehicle.geometry.wheelbase
    a = geo.front.x
    b = l - a
    m = vehicle.mass
    index = m.sprung_pitch_inertia / (m.sprung * a * b)
    f0 = speed / (2.0 * l)
    return {"dynamic_index": index, "wheelbase_delay": l / speed,
            "wheelbase_filter_frequencies": [f0 * (2 * k + 1) for k in range(int(20.0 / (2 * f0)) + 1)
                                             if f0 * (2 * k + 1) <= 20.0],
            "seat_fraction_of_wheelbase": seat_x / l, "seat_y": vehicle.seat.y,
            "contact_length_front": vehicle.tyre_contact_length("front"),
            "contact_length_rear": vehicle.tyre_contact_length("rear"),
            "rear_roll_centre_height": vehicle.geometry.roll_centre_height_rear}


def _reason(metric: str, causes: dict, ratios: dict[str, float]) -> str:
    """The physical reasons a ranking can differ for ``metric``, with the numbers."""
    spread = max(ratios.values()) - min(ratios.values())
    parts = [f"the full car / lumped ratio varies by {100 * spread:.0f} % between the sets "
             f"({', '.join(f'{k}: {v:.2f}' for k, v in ratios.items())})"]
    wf = ", ".join(f"{f:.1f}" for f in causes["wheelbase_filter_frequencies"][:4])
    if metric.startswith("seat"):
        parts.append(f"seat position: the seat sits {100 * causes['seat_fraction_of_wheelbase']:.0f} % of the "
                     "wheelbase behind the front axle, where the lumped prediction is a rigid beam between the two "
                     "axle models; the full car's body pitches and rolls with both axles' inputs (dynamic index "
                     f"{causes['dynamic_index']:.2f}), and the seat is {causes['seat_y']:.2f} m off the centre line")
    elif "acceleration" in metric:
        parts.append(f"pitch coupling: the body's dynamic index is {causes['dynamic_index']:.2f} (1 would "
                     "decouple the axles; the lumped models assume it), so each axle line also moves with the "
                     "other axle's input")
        parts.append(f"wheelbase filtering: the rear input follows the front by {causes['wheelbase_delay']:.3f} "
                     f"s, bounce inputs cancel near {wf} Hz, which the quarter and half car cannot show")
    else:
        parts.append(f"pitch coupling and wheelbase filtering change the body's motion above each wheel "
                     f"(dynamic index {causes['dynamic_index']:.2f}; cancellation near {wf} Hz), and with it the "
                     "suspension force on the tyre")
        parts.append(f"tyre enveloping: the full car's rays average the road over one mean contact length, the "
                     f"lumped models over {causes['contact_length_front']:.3f} m (front) and "
                     f"{causes['contact_length_rear']:.3f} m (rear)")
    if metric.startswith("rear"):
        parts.append("roll coupling: the full car's body is rolled by both axles (the front input l/v earlier), and "
                     f"its rear axle rolls about a roll centre {causes['rear_roll_centre_height']:.2f} m above the "
                     "road, so the tyres' lateral forces resist the axle's roll; the half car has vertical tyre "
                     "springs only")
    return "; ".join(parts)


TIE = 0.01  # two sets closer than this (relative) in a fidelity are a tie there: no ranking conflict


def _ranking(values: dict[str, float]) -> list[str]:
    return sorted(values, key=lambda k: values[k])


def rankings_agree(a: dict[str, float], b: dict[str, float], tie: float = TIE) -> bool:
    """Whether the sets rank the same by metric values ``a`` (one fidelity) and ``b`` (the other): every
    pair of sets is in the same order in both, unless it is a tie (closer than ``tie``, relative [-]) in
    either."""
    names = list(a)
    for i, x in enumerate(names):
        for y in names[i + 1:]:
            ties = [abs(d[x] - d[y]) <= tie * max(abs(d[x]), abs(d[y])) for d in (a, b)]
            if not any(ties) and (a[x] < a[y]) != (b[x] < b[y]):
                return False
    return True


def compare_ride(sets, vehicle: Vehicle | None = None, manoeuvre="ride_iso8608", load_states=None,
                 dt: float = 1e-3, shorten: float | None = None, recorder_for=None, frfs: bool = True,
                 records: dict | None = None) -> dict:
    """Run every suspension set of ``sets`` (the first is the reference, normally "initial") through the
    ride ``manoeuvre`` on the full car and the lumped models, in each of ``load_states`` (default: all
    the vehicle description's). ``vehicle`` defaults to the shipped van; ``dt`` [s] is the full car's
    step, ``shorten`` [-] (0 < shorten <= 1) shortens the ride (tests), ``recorder_for(set_name,
    load_state)`` may return a recorder for each full-car run (MCAP), ``frfs`` adds the transfer functions
    of the reference set. ``records`` maps (set name, load state) to the RunRecord of a full-car run made
    already, the same run this function would make (e.g. in a worker process, or read back from its
    recording): those runs are taken, not run again.

    Returns the ``cross_fidelity`` block of summary.json: manoeuvre, road, speed [m/s], the physical
    causes' numbers, and per load state the sets' metrics (lumped, full car, change against the
    reference in each fidelity), the seat metrics, the rankings and their agreement (a difference
    within TIE is a tie) with reasons, and
    the transfer functions (f [Hz], |H| and coherence) of the reference set.
    """
    sets = list(sets)
    if not sets:
        raise ValueError("compare_ride needs at least one suspension set")
    names = [s.name for s in sets]
    if len(set(names)) != len(names):
        raise ValueError(f"the suspension sets' names repeat: {names}")
    base = vehicle or load_vehicle()
    m = load_manoeuvre(manoeuvre)
    if m.type != "ride":
        raise ValueError(f"{m.source}: the ride comparison needs a ride manoeuvre, this is a {m.type}")
    states = list(load_states) if load_states is not None else list(base.load_states) or [base.load_state]
    out = {"manoeuvre": m.name, "road": m.road, "speed": m["speed"]["entry_kmh"] / 3.6,
           "reference_set": names[0], "sets": names, "load_states": {}}
    for ls in states:
        v = base.with_load_state(ls)
        block = {"sets": {}, "rankings": {}}
        road = ride_road(m, v)
        road_inputs = {}  # (speed [m/s], duration [s]) -> the lumped models' inputs in this load state
        for s in sets:
            rec = (records or {}).get((s.name, ls))
            if rec is None:
                rec = run_manoeuvre(m, s, vehicle=v, dt=dt, shorten=shorten,
                                    recorder=recorder_for(s.name, ls) if recorder_for else None)
            if not rec.summary.get("passed"):
                raise RuntimeError(f"the ride run of {s.name!r} ({ls}) did not complete: "
                                   f"{rec.summary.get('termination') or rec.summary.get('error')}")
            mr = rec.header.metadata["manoeuvre"]
            r = mr["ride"]
            speed = mr["speed"]["entry_kmh"] / 3.6
            inputs_key = (speed, r["duration_s"])
            if inputs_key not in road_inputs:
                road_inputs[inputs_key] = lumped_inputs(v, road, speed, r["duration_s"])
            q, h, (mq, mh) = lumped_ride(v, s, road, speed, r["duration_s"], r["transient_cut_s"],
                                         road_inputs=road_inputs[inputs_key])
            entry = {"lumped": {}, "full_car": {}, "seat": {k: rec.summary[k] for k in SEAT_KEYS},
                     "pitch_rms": rec.summary["pitch_rms"], "roll_rms": rec.summary["roll_rms"],
                     "roll_rms_half_car": mh.roll_rms}
            fraction = rec.summary["seat_x"] / v.geometry.wheelbase
            for metric, (model, key, full_keys, _) in METRICS.items():
                if model == "seat":
                    entry["lumped"][metric] = lumped_seat(q, h, fraction, v.geometry.wheelbase / speed,
                                                          r["transient_cut_s"])
                else:
                    entry["lumped"][metric] = float(getattr(mq if model == "quarter" else mh, key))
                entry["full_car"][metric] = max(float(rec.summary[k]) for k in full_keys)
            block["sets"][s.name] = entry
            if frfs and s is sets[0]:
                stretch = ride_stretch(load_manoeuvre(mr))
                full = ride_frfs(rec, v, road, stretch)
                fs = 1.0 / rec.header.sample_dt
                lump = lumped_frfs(q, h, road, speed, fs, r["transient_cut_s"])
                block["frf"] = {k: {"f": full[k].f.tolist(), "full_car": np.abs(full[k].H).tolist(),
                                    "coherence": full[k].coherence.tolist(), "f_lumped": lump[k].f.tolist(),
                                    "lumped": np.abs(lump[k].H).tolist(),
                                    "coherence_lumped": lump[k].coherence.tolist()} for k in full}
            seat_x = rec.summary["seat_x"]
        ref = block["sets"][names[0]]
        for s in names:
            e = block["sets"][s]
            e["change"] = {fid: {k: e[fid][k] / ref[fid][k] - 1.0 for k in METRICS} for fid in ("lumped", "full_car")}
        causes = physical_causes(v, out["speed"], seat_x)
        block["causes"] = causes
        for metric in METRICS:
            lumped = {s: block["sets"][s]["lumped"][metric] for s in names}
            full = {s: block["sets"][s]["full_car"][metric] for s in names}
            rl, rf = _ranking(lumped), _ranking(full)
            item = {"lumped": rl, "full_car": rf, "agree": rankings_agree(lumped, full)}
            if not item["agree"]:
                item["reason"] = _reason(metric, causes, {s: full[s] / lumped[s] for s in names})
            block["rankings"][metric] = item
        block["agree"] = all(i["agree"] for i in block["rankings"].values())
        out["load_states"][ls] = block
    out["agree"] = all(b["agree"] for b in out["load_states"].values())
    return out


def agreement_table(block: dict) -> list[dict]:
    """Rows (load state, metric, set, lumped, full car, changes [-], ratio full/lumped [-]) of a
    ``cross_fidelity`` block, for reports."""
    rows = []
    for ls, b in block["load_states"].items():
        for metric in METRICS:
            for s, e in b["sets"].items():
                lv, fv = e["lumped"][metric], e["full_car"][metric]
                rows.append({"load_state": ls, "metric": metric, "set": s, "lumped": lv, "full_car": fv,
                             "change_lumped": e["change"]["lumped"][metric],
                             "change_full_car": e["change"]["full_car"][metric],
                             "ratio": fv / lv if lv else math.nan})
    return rows
