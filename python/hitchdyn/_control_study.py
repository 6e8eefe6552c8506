"""The control part of the study (SAE 2003-01-1321, Figs. 11-13, findings F10-F13).

:func:`run` designs the three rear-steer schemes over a speed schedule for a parameter set,
draws Figs. 11-13 (PNG) and checks F10-F13 by numbers. ``hitchdyn.study`` calls it and adds its
findings to the report.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from . import _core
from ._findings import Finding
from ._model import kph, linear_model
from ._params import Params
from .control import (
    Design,
    GainSchedule,
    default_weights,
    design,
    design_schedule,
    fixed_schedule,
    simulate_closed_loop,
)

U_DESIGN_KPH = 120.0          #: design speed of Fig. 11 and of the fixed gains of F13 [km/h]
U_MAX_KPH = 300.0             #: highest speed of the schedule and of the critical-speed search [km/h]
STEP_DEG = 1.0                #: front step steer of Fig. 11 [deg]
TS = 1e-3                     #: controller sample time [s] (1 kHz)
ZETA_WELL_DAMPED = 0.7        #: F10: "well damped" vehicle mode
DZETA_SLIGHT = 0.1            #: F10: a change of the trailer damping below this is "slight"
DZETA_STRONG = 0.2            #: F11/F12: a rise of the trailer damping of at least this is "strong"


def _kph(v) -> np.ndarray:
    return np.asarray(v, dtype=float) / 3.6


def _schedule_speeds() -> np.ndarray:
    # 5 km/h steps below 60 km/h, where the gains change fastest with speed
    return _kph(np.concatenate([np.arange(10.0, 60.0, 5.0), np.arange(60.0, 130.0, 10.0),
                                np.arange(140.0, U_MAX_KPH + 1.0, 20.0)]))


def _pair(A4: np.ndarray, label: str) -> Tuple[float, float]:
    """(omega_n, zeta) of the mode ``label`` of a 4 x 4 car-trailer matrix (issue-3 modal labels)."""
    from .analysis import modal

    m = modal(A4)
    try:
        return m.pair(label)
    except ValueError:
        return m.frequency_of(label), m.damping_of(label)


def _closed_matrix(p: Params, u: float, Kx: np.ndarray) -> np.ndarray:
    A, B = linear_model(p, u)
    return A - np.outer(B[:, 1], Kx)


def _abscissa(p: Params, u: float, Kx: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(_closed_matrix(p, u, Kx)).real))


def critical_speed_closed(p: Params, schedule: Optional[GainSchedule], u_min: float, u_max: float, n: int = 300) -> float:
    """Lowest speed in ``[u_min, u_max]`` where ``A(u) - B2(u) K_x(u)`` loses stability.

    ``K_x(u)`` is interpolated from ``schedule`` (held at its ends); ``schedule=None`` is the open
    loop. Grid of ``n`` intervals, crossing bisected to 1e-6 relative. ``math.inf`` when stable.
    """
    def gain(u):
        return np.zeros(4) if schedule is None else schedule.gains(u)[0]

    us = np.linspace(u_min, u_max, n + 1)
    prev = us[0]
    for u in us:
        if _abscissa(p, u, gain(u)) >= 0:
            lo, hi = prev, u
            while hi - lo > 1e-6 * hi:
                mid = 0.5 * (lo + hi)
                if _abscissa(p, mid, gain(mid)) >= 0:
                    hi = mid
                else:
                    lo = mid
            return float(hi)
        prev = u
    return math.inf


def _step_runs(p: Params, schedules: Dict[str, GainSchedule], u: float, T: float = 5.0):
    t = np.arange(0.0, T + 0.5 * TS, TS)
    df = np.full_like(t, math.radians(STEP_DEG))
    df[0] = 0.0
    out = {}
    for name, s in schedules.items():
        ctl = s.controller(p, Ts=TS, max_angle=math.radians(10.0), max_rate=math.radians(100.0))
        out[name] = simulate_closed_loop(p, u, ctl, t, df, model="nonlinear")
    return t, df, out


def _tracking_error(res) -> Dict[str, float]:
    """RMS of (v - v_d) and (r - r_d) relative to the RMS of the reference response."""
    ev = res.x[:, 0] - res.x_ref[:, 0]
    er = res.x[:, 1] - res.x_ref[:, 1]
    return {"v": float(np.sqrt(np.mean(ev ** 2)) / max(np.sqrt(np.mean(res.x_ref[:, 0] ** 2)), 1e-12)),
            "r": float(np.sqrt(np.mean(er ** 2)) / max(np.sqrt(np.mean(res.x_ref[:, 1] ** 2)), 1e-12))}


def _cost_terms(d: Design) -> float:
    """The tracking part of a design's cost: the w2 (v - v_d)^2 + w3 (r - r_d)^2 terms."""
    import scipy.linalg as sla

    prob = d._problem
    Acl = prob.Az - prob.Bu @ d.K_dev.reshape(1, 6)
    C = prob.Ce[2:]
    P = sla.solve_continuous_lyapunov(Acl.T, -(C.T @ prob.W[2:, 2:] @ C))
    return float(np.trace(P @ prob.X0))


def run(p: Params, out_dir, progress: Optional[Callable[[str], None]] = None) -> Tuple[List[Finding], List[str]]:
    """Figs. 11-13 and findings F10-F13 for the parameter set ``p``.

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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    say = progress if progress is not None else (lambda s: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    weights, rho = default_weights(p)
    speeds = _schedule_speeds()
    u120 = kph(U_DESIGN_KPH)
    say(f"  control: weights w1, w2, w3 = {weights[0]:.3g}, {weights[1]:.3g}, {weights[2]:.3g}; rho = {rho:.3g}")
    schedules: Dict[str, GainSchedule] = {}
    for scheme in ("vehicle", "trailer", "full"):
        say(f"  control: designing the {scheme!r} scheme at {speeds.size} speeds")
        schedules[scheme] = design_schedule(p, speeds, scheme, weights, rho)
    # hitch-rate feedback only for Fig. 13 (10-120 km/h)
    schedules["hitch_rate"] = design_schedule(p, speeds[speeds <= u120 * (1 + 1e-12)], "hitch_rate", weights, rho)
    at120: Dict[str, Design] = {s: design(p, u120, s, weights, rho) for s in ("vehicle", "trailer", "full")}
    A120, _ = linear_model(p, u120)
    wn_v0, z_v0 = _pair(A120, "vehicle")
    wn_t0, z_t0 = _pair(A120, "trailer")
    zeta = {s: (_pair(d.closed_loop, "vehicle")[1], _pair(d.closed_loop, "trailer")[1]) for s, d in at120.items()}

    figures: List[str] = []
    # ---- Fig. 11: time responses at 120 km/h
    say("  control: Fig. 11, step steer at 120 km/h under the three schemes")
    t, df, runs = _step_runs(p, {s: schedules[s] for s in ("vehicle", "trailer", "full")}, u120)
    track = {s: _tracking_error(r) for s, r in runs.items()}
    fig, axs = plt.subplots(2, 2, figsize=(10, 7))
    ref = runs["full"]
    axs[0, 0].plot(ref.t, ref.x_ref[:, 0], "k--", lw=2, label="vehicle reference")
    axs[0, 1].plot(ref.t, np.degrees(ref.x_ref[:, 1]), "k--", lw=2, label="vehicle reference")
    labels = {"vehicle": "feedback from vehicle (10)", "trailer": "feedback from trailer (11)", "full": "full state feedback (12)"}
    for s, r in runs.items():
        axs[0, 0].plot(r.t, r.x[:, 0], label=labels[s])
        axs[0, 1].plot(r.t, np.degrees(r.x[:, 1]), label=labels[s])
        axs[1, 0].plot(r.t, np.degrees(r.x[:, 2]), label=labels[s])
        axs[1, 1].plot(r.t, np.degrees(r.x[:, 3]), label=labels[s])
    f120 = at120["full"]._problem.De[1] * -1.0
    axs[1, 1].axhline(math.degrees(f120 * math.radians(STEP_DEG)), color="k", ls="--", lw=1, label="theta_dss (7)")
    for ax, yl in zip(axs.flat, ["Vehicle sideslip v (m/s)", "Vehicle yaw rate (deg/s)", "Hitch angle rate (deg/s)",
                                 "Hitch angle (deg)"]):
        ax.set_xlabel("Time (s)")
        ax.set_ylabel(yl)
        ax.grid(True, alpha=0.3)
    axs[0, 1].legend(fontsize=8)
    fig.suptitle(f"Fig. 11: step steer {STEP_DEG:g} deg at {U_DESIGN_KPH:g} km/h, nonlinear model, controller at 1 kHz")
    fig.tight_layout()
    fig.savefig(out / "fig11_control_time_response.png", dpi=110)
    plt.close(fig)
    figures.append("fig11_control_time_response.png")

    # ---- Figs. 12, 13: poles over speed
    say("  control: Figs. 12, 13, closed-loop poles over speed")
    pole_speeds = _kph(np.arange(50.0, 121.0, 10.0))
    pole_speeds13 = _kph(np.arange(10.0, 121.0, 10.0))

    def poles(schedule, us):
        return np.array([np.linalg.eigvals(_closed_matrix(p, u, schedule.gains(u)[0] if schedule else np.zeros(4)))
                         for u in us])

    def bicycle_poles(us):
        from ._model import bicycle_model

        return np.array([np.linalg.eigvals(bicycle_model(p, u)[0]) for u in us])

    fig, ax = plt.subplots(figsize=(7, 5))
    bp = bicycle_poles(pole_speeds)
    ax.plot(bp.real.ravel(), np.abs(bp.imag).ravel(), "ks", mfc="none", label="vehicle only")
    ol = poles(None, pole_speeds)
    ax.plot(ol.real.ravel(), np.abs(ol.imag).ravel(), "o", color="0.6", mfc="none", label="vehicle with trailer, open loop")
    cl = poles(schedules["vehicle"], pole_speeds)
    ax.plot(cl.real.ravel(), np.abs(cl.imag).ravel(), "b^", label="vehicle with trailer, vehicle-state feedback")
    ax.set_xlabel("Real part (rad/s)")
    ax.set_ylabel("Imaginary part (rad/s)")
    ax.set_title("Fig. 12: poles under vehicle-state feedback (50-120 km/h)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig12_poles_vehicle_feedback.png", dpi=110)
    plt.close(fig)
    figures.append("fig12_poles_vehicle_feedback.png")

    fig, ax = plt.subplots(figsize=(7, 5))
    ol = poles(None, pole_speeds13)
    ax.plot(ol.real.ravel(), np.abs(ol.imag).ravel(), "o", color="0.6", mfc="none", label="open loop")
    cl = poles(schedules["trailer"], pole_speeds13)
    ax.plot(cl.real.ravel(), np.abs(cl.imag).ravel(), "r^", label="trailer-state feedback (phi, theta)")
    clr = poles(schedules["hitch_rate"], pole_speeds13)
    ax.plot(clr.real.ravel(), np.abs(clr.imag).ravel(), "gv", label="hitch-angle-rate feedback only (theta gain 0)")
    ax.set_xlabel("Real part (rad/s)")
    ax.set_ylabel("Imaginary part (rad/s)")
    ax.set_title("Fig. 13: poles under trailer-state / hitch-rate feedback (10-120 km/h)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig13_poles_trailer_feedback.png", dpi=110)
    plt.close(fig)
    figures.append("fig13_poles_trailer_feedback.png")

    # ---- findings
    findings: List[Finding] = []
    terms = {s: _cost_terms(d) for s, d in at120.items()}
    zv_v, zt_v = zeta["vehicle"]
    findings.append(Finding(
        id="F10",
        title="Vehicle-state feedback (10) keeps the vehicle mode well damped but moves the trailer mode only slightly (Fig. 12)",
        predicate=f"zeta_vehicle(vehicle fb, 120 km/h) >= {ZETA_WELL_DAMPED} and |dzeta_trailer| < {DZETA_SLIGHT}",
        measured={"zeta_vehicle_closed": zv_v, "zeta_vehicle_open": z_v0, "zeta_trailer_open": z_t0,
                  "zeta_trailer_closed": zt_v, "dzeta_trailer": zt_v - z_t0},
        holds=bool(zv_v >= ZETA_WELL_DAMPED and abs(zt_v - z_t0) < DZETA_SLIGHT),
        figures=["fig12_poles_vehicle_feedback.png", "fig11_control_time_response.png"],
        note="Pair damping (omega_n, zeta of the labelled pair) of A - B2 K_x at the 120 km/h design; "
             f"weights w = {tuple(round(w, 4) for w in weights)}, rho = {rho:.4g}."))
    zv_t, zt_t = zeta["trailer"]
    findings.append(Finding(
        id="F11",
        title="Trailer-state feedback (11) damps the trailer mode strongly but moves the vehicle away from the reference (Figs. 11, 13)",
        predicate=f"dzeta_trailer(trailer fb) >= {DZETA_STRONG} and yaw-rate tracking error(trailer fb) > "
                  "that of vehicle-state and of full-state feedback",
        measured={"zeta_trailer_open": z_t0, "zeta_trailer_closed": zt_t, "dzeta_trailer": zt_t - z_t0,
                  "yaw_rate_error_trailer_fb": track["trailer"]["r"], "yaw_rate_error_vehicle_fb": track["vehicle"]["r"],
                  "yaw_rate_error_full_fb": track["full"]["r"], "sideslip_error_trailer_fb": track["trailer"]["v"],
                  "sideslip_error_vehicle_fb": track["vehicle"]["v"], "sideslip_error_full_fb": track["full"]["v"],
                  "tracking_cost_trailer_fb": terms["trailer"], "tracking_cost_vehicle_fb": terms["vehicle"],
                  "tracking_cost_full_fb": terms["full"]},
        holds=bool(zt_t - z_t0 >= DZETA_STRONG and track["trailer"]["r"] > max(track["vehicle"]["r"], track["full"]["r"])),
        figures=["fig13_poles_trailer_feedback.png", "fig11_control_time_response.png"],
        note="Tracking error (the predicate): RMS(r - r_d)/RMS(r_d) over the 5 s step of Fig. 11 (nonlinear model, "
             "1 kHz controller); sideslip likewise. Also reported: the tracking part of the design cost, "
             "w2 (v - v_d)^2 + w3 (r - r_d)^2 integrated over the step (Lyapunov), at 120 km/h."))
    costs = {s: np.array([d.cost for d in schedules[s].designs]) for s in ("vehicle", "trailer", "full")}
    lowest = bool(np.all(costs["full"] <= np.minimum(costs["vehicle"], costs["trailer"]) * (1 + 1e-9)))
    zv_f, zt_f = zeta["full"]
    findings.append(Finding(
        id="F12",
        title="Full-state feedback (12) both damps the trailer mode and tracks the reference best (Fig. 11)",
        predicate=f"cost(full) <= cost(vehicle), cost(trailer) at every schedule speed, dzeta_trailer(full) >= {DZETA_STRONG}, "
                  "and full has the smallest yaw-rate tracking error",
        measured={"cost_full_120": at120["full"].cost, "cost_vehicle_120": at120["vehicle"].cost,
                  "cost_trailer_120": at120["trailer"].cost, "zeta_trailer_closed": zt_f, "dzeta_trailer": zt_f - z_t0,
                  "yaw_rate_error_full_fb": track["full"]["r"]},
        holds=bool(lowest and zt_f - z_t0 >= DZETA_STRONG and track["full"]["r"] <= min(track["vehicle"]["r"], track["trailer"]["r"])),
        figures=["fig11_control_time_response.png"],
        note="Cost: the step-steer cost trace(P X0) in deviation coordinates, per unit front step (see hitchdyn.control)."))
    u_max = kph(U_MAX_KPH)
    say("  control: F13, critical speeds")
    u_min = float(speeds[0])  # below the schedule the controller falls back to delta_r = 0
    uc_open = critical_speed_closed(p, None, u_min, u_max)
    measured13: Dict[str, float] = {"critical_speed_open_kph": uc_open * 3.6}
    raised = []
    for s in ("vehicle", "trailer", "full"):
        uc_s = critical_speed_closed(p, schedules[s], u_min, u_max)
        uc_f = critical_speed_closed(p, fixed_schedule(at120[s], speeds), u_min, u_max)
        measured13[f"critical_speed_{s}_schedule_kph"] = uc_s * 3.6
        measured13[f"critical_speed_{s}_fixed120_kph"] = uc_f * 3.6
        raised.append(uc_s > uc_open and uc_f > uc_open)
    decidable = math.isfinite(uc_open)
    note13 = (f"Search from {speeds[0] * 3.6:g} to {U_MAX_KPH:g} km/h (the schedule's range) on a 300-interval grid, "
              "bisected; inf = stable throughout. Schedule: gains interpolated linearly between the design speeds "
              "(a loss of stability between two stable designs is a property of the interpolated schedule).")
    if not decidable:
        note13 += (" The open-loop combination of this parameter set is stable up to the search limit, so there is "
                   "no critical speed to raise: the finding cannot be decided here (reported as not holding).")
    findings.append(Finding(
        id="F13",
        title="Each scheme raises the critical speed over the open-loop combination",
        predicate="critical speed (schedule) > open-loop and critical speed (gains fixed at 120 km/h) > open-loop, for all three",
        measured=measured13,
        holds=bool(decidable and all(raised)),
        figures=["fig12_poles_vehicle_feedback.png", "fig13_poles_trailer_feedback.png"],
        note=note13))
    return findings, figures
