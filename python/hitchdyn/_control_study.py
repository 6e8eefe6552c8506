"""The control part of the study (SAE 2003-01-1321, Figs. 11-13, findings F10-F13) and the checks
of what the controller delivers by default.

:func:`run` designs the three rear-steer schemes over a speed schedule, draws Figs. 11-13, the
trade-off curves and the closed-loop stability maps, and decides:

* F10-F12 as the paper states them, and F11, F12 restated on the trade-off curves (F11b, F12b);
* F13 (each scheme raises the critical speed) on the study's set and on every snaking preset;
* T1-T3: what the default design delivers (trailer damping, the kick test, the snaking presets),
  for the default limits and for the stability-first limits;
* A1: the cost of the actuator's lag and of a 100 Hz controller with one or two samples of
  latency; M1: the gain, phase and delay margins at the rear-steer input;
* L1: whether the full-state step of Fig. 11 ends in a limit cycle of the controller's command
  rate limit, which the linear loop (plant, actuator lag, 1 kHz zero-order hold) does not have.

Every predicate is fixed in this module before it is computed; the numbers are reported as they
come out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from . import _control_figs as figs
from . import _control_targets as targets
from ._findings import Finding
from ._model import kph, linear_model
from ._params import Params, presets
from .control.stability import loop_gain
from .control import (
    Actuator,
    Controller,
    Design,
    GainSchedule,
    closed_loop_critical_speed,
    design,
    design_schedule,
    actuator_defaults,
    fixed_schedule,
    sampled_loop,
    simulate_closed_loop,
    tradeoff,
)

U_DESIGN_KPH = 120.0          #: design speed of Fig. 11 and of the fixed gains of F13 [km/h]
U_MAX_KPH = 300.0             #: highest speed of the schedule and of the critical-speed search [km/h]
STEP_DEG = 1.0                #: front step steer of Fig. 11 [deg]
TS = 1e-3                     #: controller sample time [s] (1 kHz)
ZETA_WELL_DAMPED = 0.7        #: F10: "well damped" vehicle mode
DZETA_SLIGHT = 0.1            #: F10: a change of the trailer damping below this is "slight"
DZETA_STRONG = 0.2            #: F11/F12: a rise of the trailer damping of at least this is "strong"
SNAKING_PRESETS = ("caravan_single_axle", "caravan_twin_axle")
#: The steps :func:`run` announces through its ``progress`` (a line each): Figs. 11, 12-13, the
#: trade-off, F13, the targets, then one per snaking preset.
STEPS = 5 + len(SNAKING_PRESETS)
SCHEMES3 = ("vehicle", "trailer", "full")
#: L1: the window of the 5 s step of Fig. 11 in which a sustained oscillation is measured [s], split
#: in two halves whose amplitudes are compared.
LC_WINDOW = (3.0, 5.0)
LC_MIN_SHARE = 0.1      #: L1: the window's hitch-rate amplitude is at least this share of its peak over the step
LC_SUSTAINED = 0.9      #: L1: amplitude over the second half / first half of the window at least this (not decaying)
LC_RATE_SHARE = 0.9     #: L1: share of the window's ticks whose command moves at the rate limit, at least this
LC_SETTLED = 1e-3       #: L1: with the rate limit lifted, the window's amplitude at most this share of the cycle's
#: L1: the controller's rate limit "lifted" [rad/s]: the 5 deg angle range crossed in 0.1 ms, 1/10 of a sample.
NO_RATE_LIMIT = 1e3


def _kph(v) -> np.ndarray:
    return np.asarray(v, dtype=float) / 3.6


def schedule_speeds() -> np.ndarray:
    """The design speeds [m/s]: 5 km/h steps below 60 km/h, where the gains change fastest, then 10 and 20."""
    return _kph(np.concatenate([np.arange(10.0, 60.0, 5.0), np.arange(60.0, 130.0, 10.0),
                                np.arange(140.0, U_MAX_KPH + 1.0, 20.0)]))


def _pair(A4: np.ndarray, label: str) -> Tuple[float, float]:
    """(omega_n, zeta) of the mode ``label`` of a 4 x 4 car-trailer matrix (modal labels)."""
    from .analysis import modal

    m = modal(A4)
    try:
        return m.pair(label)
    except ValueError:
        return m.frequency_of(label), m.damping_of(label)


@dataclass
class Setup:
    """The designs of one parameter set and limit set."""

    p: Params
    limits: str
    speeds: np.ndarray
    schedules: Dict[str, GainSchedule]
    at120: Dict[str, Design]


def make_setup(p: Params, limits: str = "default", hitch_rate: bool = False) -> Setup:
    """Schedules of the three schemes (and hitch-rate feedback to 120 km/h for Fig. 13) and the 120 km/h designs."""
    sp = schedule_speeds()
    u120 = kph(U_DESIGN_KPH)
    sch = {s: design_schedule(p, sp, s, limits=limits, progress=False) for s in SCHEMES3}
    if hitch_rate:
        sch["hitch_rate"] = design_schedule(p, sp[sp <= u120 * (1 + 1e-12)], "hitch_rate", limits=limits, progress=False)
    at120 = {s: design(p, u120, s, limits=limits) for s in SCHEMES3}
    return Setup(p=p, limits=limits, speeds=sp, schedules=sch, at120=at120)


# ----------------------------------------------------------------------------- measurements
def step_runs(p: Params, schedules: Dict[str, GainSchedule], u: float, T: float = 5.0):
    """The 1 deg step at ``u`` under each schedule: nonlinear model, the C++ controller at 1 kHz."""
    t = np.arange(0.0, T + 0.5 * TS, TS)
    df = np.full_like(t, math.radians(STEP_DEG))
    df[0] = 0.0
    out = {}
    for name, s in schedules.items():
        ctl = s.controller(p, Ts=TS)
        out[name] = simulate_closed_loop(p, u, ctl, t, df, model="nonlinear")
    return out


def tracking_error(res) -> Dict[str, float]:
    """RMS of (v - v_d) and (r - r_d) relative to the RMS of the reference response."""
    ev = res.x[:, 0] - res.x_ref[:, 0]
    er = res.x[:, 1] - res.x_ref[:, 1]
    return {"v": float(np.sqrt(np.mean(ev ** 2)) / max(np.sqrt(np.mean(res.x_ref[:, 0] ** 2)), 1e-12)),
            "r": float(np.sqrt(np.mean(er ** 2)) / max(np.sqrt(np.mean(res.x_ref[:, 1] ** 2)), 1e-12))}


def kick_rms(p: Params, schedule: GainSchedule, u: float, Ts: float = TS, latency: int = 0) -> float:
    """RMS of the hitch-angle rate from 1 s to 5 s after a kick (phi(0) = 2 deg/s, no steer) [rad/s]:
    nonlinear model, the controller at ``Ts`` with ``latency`` samples of delay, the default actuator."""
    t = np.arange(0.0, 5.0 + 0.5e-3, 1e-3)
    ctl = schedule.controller(p, Ts=Ts)
    r = simulate_closed_loop(p, u, ctl, t, np.zeros_like(t), x0=[0.0, 0.0, math.radians(targets.KICK_RATE_DEG_S), 0.0],
                             latency=latency)
    m = r.t >= 1.0
    return float(np.sqrt(np.mean(r.x[m, 2] ** 2)))


def _amplitude(res, k: int, t0: float, t1: float) -> float:
    """Half the peak-to-peak of state ``k`` of a run over ``t0 <= t <= t1`` (SI units; nan if the run
    stopped before the window)."""
    m = (res.t >= t0) & (res.t <= t1)
    return float(np.ptp(res.x[m, k])) / 2.0 if np.any(m) else math.nan


def _period(res, k: int, t0: float, t1: float) -> float:
    """Mean time between upward crossings of state ``k``'s mean over ``t0 <= t <= t1`` [s] (nan if fewer than 3)."""
    m = (res.t >= t0) & (res.t <= t1)
    if not np.any(m):
        return math.nan
    y = res.x[m, k] - np.mean(res.x[m, k])
    up = np.flatnonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))
    return float(np.mean(np.diff(res.t[m][up]))) if up.size >= 3 else math.nan


def _step(p: Params, schedule: GainSchedule, u: float, max_rate: float, actuator: Optional[Actuator] = None):
    """The step of :func:`step_runs` under one schedule, with the controller's rate limit ``max_rate``."""
    t = np.arange(0.0, 5.0 + 0.5 * TS, TS)
    df = np.full_like(t, math.radians(STEP_DEG))
    df[0] = 0.0
    ctl = Controller(p, schedule, Ts=TS, max_rate=max_rate)
    return simulate_closed_loop(p, u, ctl, t, df, model="nonlinear", actuator=actuator)


def limit_cycle(p: Params, schedules: Dict[str, GainSchedule], runs, u: float) -> Dict[str, float]:
    """What the step of Fig. 11 does in :data:`LC_WINDOW` under full-state feedback (the L1 numbers).

    ``runs`` are :func:`step_runs`' results at ``u``. The hitch-rate amplitude (half peak-to-peak)
    over the window and over its halves, the period, the command's range and the share of ticks at
    the rate limit, the poles of the linear sampled loop (linear plant, the default actuator's lag,
    zero-order hold at ``TS``), and the same step with the controller's rate limit lifted and with
    an ideal actuator. Angles in deg, rates in deg/s, the amplitudes of the other schemes beside."""
    act = actuator_defaults()
    r = runs["full"]
    t0, t1 = LC_WINDOW
    tm = 0.5 * (t0 + t1)
    m = (r.t >= t0) & (r.t <= t1)
    cmd = r.delta_r[m] if np.count_nonzero(m) >= 2 else np.full(2, math.nan)  # a run stopped before the window
    steps = np.abs(np.diff(cmd))
    at_rate = steps >= (1.0 - 1e-6) * act["max_rate"] * TS
    Kx = loop_gain(schedules["full"], u)[0]
    z = np.linalg.eigvals(sampled_loop(p, u, Kx, Ts=TS, tau=act["tau"]).closed())
    s = np.log(z.astype(complex)) / TS
    lifted = _step(p, schedules["full"], u, NO_RATE_LIMIT)
    ideal = _step(p, schedules["full"], u, act["max_rate"], Actuator.ideal())
    out = {
        "hitch_rate_amplitude_deg_s": math.degrees(_amplitude(r, 2, t0, t1)),
        "hitch_rate_peak_deg_s": math.degrees(float(np.max(np.abs(r.x[:, 2])))),
        "hitch_rate_amplitude_first_half_deg_s": math.degrees(_amplitude(r, 2, t0, tm)),
        "hitch_rate_amplitude_second_half_deg_s": math.degrees(_amplitude(r, 2, tm, t1)),
        "yaw_rate_amplitude_deg_s": math.degrees(_amplitude(r, 1, t0, t1)),
        "hitch_angle_amplitude_deg": math.degrees(_amplitude(r, 3, t0, t1)),
        "period_s": _period(r, 2, t0, t1),
        "command_min_deg": math.degrees(float(np.min(cmd))),
        "command_max_deg": math.degrees(float(np.max(cmd))),
        "command_rate_max_deg_s": math.degrees(float(np.max(steps)) / TS),
        "rate_limit_deg_s": math.degrees(act["max_rate"]),
        "angle_limit_deg": math.degrees(act["max_angle"]),
        "share_of_ticks_at_rate_limit": float(np.mean(at_rate)),
        "sampled_loop_max_abs_z": float(np.max(np.abs(z))),
        "sampled_loop_fastest_pole_real_1_s": float(s[np.argmin(s.real)].real),
        "sampled_loop_fastest_pole_imag_rad_s": float(abs(s[np.argmin(s.real)].imag)),
        "hitch_rate_amplitude_rate_limit_lifted_deg_s": math.degrees(_amplitude(lifted, 2, t0, t1)),
        "yaw_rate_error_full_fb_rate_limit_lifted": tracking_error(lifted)["r"],
        "hitch_rate_amplitude_ideal_actuator_deg_s": math.degrees(_amplitude(ideal, 2, t0, t1)),
    }
    for sch in ("vehicle", "trailer"):
        out[f"hitch_rate_amplitude_{sch}_fb_deg_s"] = math.degrees(_amplitude(runs[sch], 2, t0, t1))
    return out


def limit_cycle_holds(lc: Dict[str, float]) -> bool:
    """L1's predicate on :func:`limit_cycle`'s numbers (see :func:`finding_limit_cycle`)."""
    a = lc["hitch_rate_amplitude_deg_s"]
    return bool(a >= LC_MIN_SHARE * lc["hitch_rate_peak_deg_s"]
                and lc["hitch_rate_amplitude_second_half_deg_s"] >= LC_SUSTAINED * lc["hitch_rate_amplitude_first_half_deg_s"]
                and lc["share_of_ticks_at_rate_limit"] >= LC_RATE_SHARE
                and lc["sampled_loop_max_abs_z"] < 1.0
                and lc["hitch_rate_amplitude_rate_limit_lifted_deg_s"] <= LC_SETTLED * a)


def finding_limit_cycle(lc: Dict[str, float]) -> Finding:
    t0, t1 = LC_WINDOW
    act = actuator_defaults()
    return Finding(
        id="L1",
        title=f"Full-state feedback (12): the {STEP_DEG:g} deg step of Fig. 11 at {U_DESIGN_KPH:g} km/h ends in a limit "
              "cycle of the controller's command rate limit, which the linear sampled loop does not have",
        predicate=f"over {t0:g}-{t1:g} s of the step: hitch-rate amplitude >= {LC_MIN_SHARE:g} x its peak over the step "
                  f"and not decaying (second half / first half >= {LC_SUSTAINED:g}), the command moving at the rate "
                  f"limit on >= {LC_RATE_SHARE:g} of the ticks; the linear sampled loop stable (all |z| < 1); and with "
                  f"the controller's rate limit lifted ({NO_RATE_LIMIT:g} rad/s) the amplitude <= {LC_SETTLED:g} x the "
                  "cycle's",
        measured=lc,
        holds=limit_cycle_holds(lc),
        figures=["fig11_control_time_response.png"],
        note=f"Amplitudes are half the peak-to-peak over the window; the period is that of the hitch rate. The sampled "
             f"loop: linear plant, the actuator's lag tau = {act['tau']:g} s, zero-order hold at {TS:g} s, the gain the "
             "controller interpolates at the speed; it has no rate or angle limit, so it cannot show a rate-limit "
             "cycle. The lifted and the ideal-actuator runs repeat the step (nonlinear model) with the controller's "
             "rate limit lifted, and with the default rate limit but an ideal actuator (no lag, no limits). The "
             "tracking errors of F11 and F12 are those of the step with the default actuator and rate limit, so the "
             "cycle, when L1 holds, is in the full-state number.")


def critical_speeds(p: Params, setup: Setup) -> Dict[str, float]:
    """Open-loop and closed-loop critical speeds [km/h], the schedule and the gains fixed at 120 km/h."""
    u_max, u_min = kph(U_MAX_KPH), float(setup.speeds[0])
    out = {"open": closed_loop_critical_speed(p, None, u_max, u_min) * 3.6}
    for s in SCHEMES3:
        out[s] = closed_loop_critical_speed(p, setup.schedules[s], u_max, u_min) * 3.6
        out[s + "_fixed120"] = closed_loop_critical_speed(p, fixed_schedule(setup.at120[s], setup.speeds),
                                                          u_max, u_min) * 3.6
    return out


# ----------------------------------------------------------------------------- the paper's findings
def finding10(setup: Setup, zeta0) -> Finding:
    zv, zt = _pair(setup.at120["vehicle"].closed_loop, "vehicle")[1], _pair(setup.at120["vehicle"].closed_loop, "trailer")[1]
    z_v0, z_t0 = zeta0
    return Finding(
        id="F10",
        title="Vehicle-state feedback (10) keeps the vehicle mode well damped but moves the trailer mode only slightly (Fig. 12)",
        predicate=f"zeta_vehicle(vehicle fb, 120 km/h) >= {ZETA_WELL_DAMPED} and |dzeta_trailer| < {DZETA_SLIGHT}",
        measured={"zeta_vehicle_closed": zv, "zeta_vehicle_open": z_v0, "zeta_trailer_open": z_t0,
                  "zeta_trailer_closed": zt, "dzeta_trailer": zt - z_t0},
        holds=bool(zv >= ZETA_WELL_DAMPED and abs(zt - z_t0) < DZETA_SLIGHT),
        figures=["fig12_poles_vehicle_feedback.png", "fig11_control_time_response.png"],
        note="Pair damping (omega_n, zeta of the labelled pair) of A - B2 K_x at the 120 km/h design, default limits.")


def _trailer_damping(setup: Setup, scheme: str, z_t0: float):
    """The trailer pair's damping ratio under ``scheme`` at 120 km/h, and its measured-dict entries."""
    zt = _pair(setup.at120[scheme].closed_loop, "trailer")[1]
    return zt, {"zeta_trailer_open": z_t0, "zeta_trailer_closed": zt, "dzeta_trailer": zt - z_t0}


def _tracking(track, *schemes) -> dict:
    return {f"yaw_rate_error_{s}_fb": track[s]["r"] for s in schemes}


def finding11(setup: Setup, track, z_t0: float) -> Finding:
    zt, damping = _trailer_damping(setup, "trailer", z_t0)
    return Finding(
        id="F11",
        title="Trailer-state feedback (11) damps the trailer mode strongly but moves the vehicle away from the reference (Figs. 11, 13)",
        predicate=f"dzeta_trailer(trailer fb) >= {DZETA_STRONG} and yaw-rate tracking error(trailer fb) > "
                  "that of vehicle-state and of full-state feedback",
        measured={**damping, **_tracking(track, "trailer", "vehicle", "full")},
        holds=bool(zt - z_t0 >= DZETA_STRONG and track["trailer"]["r"] > max(track["vehicle"]["r"], track["full"]["r"])),
        figures=["fig13_poles_trailer_feedback.png", "fig11_control_time_response.png"],
        note="Tracking error: RMS(r - r_d)/RMS(r_d) over the 5 s step of Fig. 11 (nonlinear model, 1 kHz controller).")


def finding12(setup: Setup, track, z_t0: float) -> Finding:
    costs = {s: np.array([d.cost for d in setup.schedules[s].designs]) for s in SCHEMES3}
    lowest = bool(np.all(costs["full"] <= np.minimum(costs["vehicle"], costs["trailer"]) * (1 + 1e-9)))
    zt, damping = _trailer_damping(setup, "full", z_t0)
    return Finding(
        id="F12",
        title="Full-state feedback (12) both damps the trailer mode and tracks the reference best (Fig. 11)",
        predicate=f"cost(full) <= cost(vehicle), cost(trailer) at every schedule speed, dzeta_trailer(full) >= {DZETA_STRONG}, "
                  "and full has the smallest yaw-rate tracking error",
        measured={**{f"cost_{s}_120": setup.at120[s].cost for s in SCHEMES3}, **damping, **_tracking(track, "full")},
        holds=bool(lowest and zt - z_t0 >= DZETA_STRONG and track["full"]["r"] <= min(track["vehicle"]["r"], track["trailer"]["r"])),
        figures=["fig11_control_time_response.png"],
        note="Cost: the step-steer cost trace(P X0) in deviation coordinates, per unit front step (see hitchdyn.control).")


def _front(table, zeta: float) -> float:
    """Least yaw-rate tracking error among a curve's points with trailer damping >= zeta (inf if none)."""
    e = table["rms_yaw_rate_error"][table["zeta_trailer"] >= zeta]
    return float(np.min(e)) if e.size else math.inf


def finding11b(tables) -> Finding:
    full, tr = tables["full"], tables["trailer"]
    worse = [bool(_front(full, z) < e) for z, e in zip(tr["zeta_trailer"], tr["rms_yaw_rate_error"])
             if math.isfinite(_front(full, z))]
    return Finding(
        id="F11b",
        title="F11 on the trade-off curves: at equal trailer damping, trailer-state feedback tracks worse than full-state feedback",
        predicate="for every point of the trailer-state curve whose trailer damping the full-state curve reaches, the least "
                  "yaw-rate RMS error of the full-state points with at least that damping is smaller than the point's",
        measured={"points_compared": len(worse), "points_where_full_tracks_better": sum(worse),
                  "zeta_trailer_max_trailer_fb": float(np.max(tr["zeta_trailer"])),
                  "zeta_trailer_max_full_fb": float(np.max(full["zeta_trailer"]))},
        holds=bool(worse and all(worse)),
        figures=["fig_tradeoff.png"],
        note="Curves at 120 km/h: rho over four decades and the hitch-rate weight over two (hitchdyn.control.tradeoff); "
             "1 deg step, nonlinear model, 1 kHz controller.")


def finding12b(tables) -> Finding:
    full = tables["full"]
    checks, reach = [], True
    for s in ("vehicle", "trailer"):
        t = tables[s]
        reach &= bool(np.max(full["zeta_trailer"]) >= np.max(t["zeta_trailer"]))
        checks += [bool(_front(full, z) <= e) for z, e in zip(t["zeta_trailer"], t["rms_yaw_rate_error"])
                   if math.isfinite(_front(full, z))]
    return Finding(
        id="F12b",
        title="F12 on the trade-off curves: the full-state curve lies on or beyond both partial curves",
        predicate="the full-state curve reaches the largest trailer damping of both partial curves, and for every partial "
                  "point it reaches, some full-state point with at least that damping has a yaw-rate RMS error no larger",
        measured={"points_compared": len(checks), "points_dominated_by_full": sum(checks), "full_reaches_max_damping": reach},
        holds=bool(reach and checks and all(checks)),
        figures=["fig_tradeoff.png"])


def finding13(name: str, cs: Dict[str, float], figures: List[str]) -> Finding:
    decidable = math.isfinite(cs["open"])
    raised = [cs[s] > cs["open"] and cs[s + "_fixed120"] > cs["open"] for s in SCHEMES3]
    note = (f"Search from 10 to {U_MAX_KPH:g} km/h (the schedule's range) at 0.25 km/h, bisected; inf = stable throughout. "
            "Gains as the real-time controller interpolates them; outside the schedule the controller falls back to "
            "zero rear steer (the open loop).")
    if not decidable:
        note += " The open loop of this set is stable up to the search limit: the finding cannot be decided here (reported as not holding)."
    return Finding(
        id="F13" if name == "study" else f"F13 ({name})",
        title=f"Each scheme raises the critical speed over the open-loop combination ({name} set)",
        predicate="critical speed (schedule) > open-loop and critical speed (gains fixed at 120 km/h) > open-loop, for all three",
        measured={f"critical_speed_{k}_kph": v for k, v in cs.items()},
        holds=bool(decidable and all(raised)), figures=figures, note=note)


# ----------------------------------------------------------------------------- the whole control part
def _paper_part(p: Params, out: Path, say) -> Tuple[List[Finding], List[str], Setup]:
    """Figs. 11-13, the trade-off figure and F10-F13 (with F11b, F12b) on the study's set."""
    setup = make_setup(p, "default", hitch_rate=True)
    u120 = kph(U_DESIGN_KPH)
    A120, _ = linear_model(p, u120)
    zeta0 = (_pair(A120, "vehicle")[1], _pair(A120, "trailer")[1])
    say("  control: Fig. 11, step steer at 120 km/h under the three schemes")
    runs = step_runs(p, {s: setup.schedules[s] for s in SCHEMES3}, u120)
    track = {s: tracking_error(r) for s, r in runs.items()}
    theta_dss = -setup.at120["full"]._problem.De[1] * math.radians(STEP_DEG)
    cycle = finding_limit_cycle(limit_cycle(p, setup.schedules, runs, u120))
    figures = [figs.fig11(runs, theta_dss, U_DESIGN_KPH, STEP_DEG, out, cycle=cycle)]
    say("  control: Figs. 12, 13, closed-loop poles over speed")
    figures.append(figs.fig_poles(p, {"open": None, "vehicle": setup.schedules["vehicle"]}, _kph(np.arange(50.0, 121.0, 10.0)),
                                  "Fig. 12: poles under vehicle-state feedback (50-120 km/h)",
                                  "fig12_poles_vehicle_feedback.png", out, bicycle=True))
    figures.append(figs.fig_poles(p, {"open": None, "trailer": setup.schedules["trailer"],
                                      "hitch_rate": setup.schedules["hitch_rate"]}, _kph(np.arange(10.0, 121.0, 10.0)),
                                  "Fig. 13: poles under trailer-state and hitch-rate feedback (10-120 km/h)",
                                  "fig13_poles_trailer_feedback.png", out))
    say("  control: trade-off curves at 120 km/h")
    tables = {s: tradeoff(p, u120, s) for s in SCHEMES3}
    figures.append(figs.fig_tradeoff(tables, out))
    findings = [finding10(setup, zeta0), finding11(setup, track, zeta0[1]), finding12(setup, track, zeta0[1]),
                finding11b(tables), finding12b(tables), cycle]
    say("  control: F13, critical speeds")
    fname, _ = figs.stability_maps(p, setup.schedules["full"], "study", out)
    figures.append(fname)
    findings.append(finding13("study", critical_speeds(p, setup), [fname]))
    return findings, figures, setup


def _snaking_part(out: Path, say) -> Tuple[List[Finding], List[str]]:
    """F13 and T3 on every snaking preset, with its closed-loop stability map."""
    findings: List[Finding] = []
    figures: List[str] = []
    for name in SNAKING_PRESETS:
        say(f"  control: the {name} preset (F13, T3, stability map)")
        q = presets()[name]
        st = make_setup(q, "default")
        cs = critical_speeds(q, st)
        fname, _ = figs.stability_maps(q, st.schedules["full"], name, out)
        figures.append(fname)
        findings += [finding13(name, cs, [fname]), targets.target3(name, cs, float(st.speeds[-1]) * 3.6)]
    return findings, figures


def run(p: Params, out_dir, progress: Optional[Callable[[str], None]] = None) -> Tuple[List[Finding], List[str]]:
    """The control part of the study for the parameter set ``p`` (see the module doc).

    Parameters
    ----------
    p : Params
    out_dir : path
        Where the PNG files go.
    progress : callable, optional
        Called with a line of text per step.

    Returns
    -------
    findings : list of Finding
    figures : list of str
        File names (in ``out_dir``) of the figures written.
    """
    say = progress if progress is not None else (lambda s: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    findings, figures, setup = _paper_part(p, out, say)
    say("  control: targets T1, T2, actuator and latency (A1), margins (M1)")
    sf = make_setup(p, "stability_first")
    for tag, st in (("default limits", setup), ("stability-first limits", sf)):
        findings += [targets.target1(st, tag), targets.target2(st, tag, kick_rms)]
    findings += [targets.actuator_cost(setup, kick_rms), targets.margins_finding(setup)]
    f, g = _snaking_part(out, say)
    return findings + f, figures + g
