"""Figures of the study's control part: Fig. 11 (step responses), Figs. 12 and 13 (poles over speed),
the trade-off curves and the closed-loop stability maps. Each function draws one PNG into ``out``
and returns its file name."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, Optional

import numpy as np

from ._figstyle import point_label, save as _save_styled, styled
from ._model import bicycle_model, linear_model
from ._params import Params
from .control import GainSchedule, closed_loop_critical_speed
from .control.stability import loop_gain

LABELS = {"vehicle": "feedback from vehicle (10)", "trailer": "feedback from trailer (11)", "full": "full state feedback (12)"}
COLORS = {"vehicle": "tab:blue", "trailer": "tab:red", "full": "tab:green", "hitch_rate": "tab:olive"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path, name: str) -> str:
    return _save_styled(fig, out, name)


def cycle_caption(cycle) -> str:
    """The line of Fig. 11's title that states the L1 finding (``cycle``) with its numbers."""
    m = cycle.measured
    if not cycle.holds:
        return (f"full state feedback (12): no rate-limit limit cycle by L1 (hitch-rate amplitude "
                f"{m['hitch_rate_amplitude_deg_s']:.3g} deg/s over the last 2 s)")
    return (f"full state feedback (12): limit cycle of the {m['rate_limit_deg_s']:.3g} deg/s command rate limit "
            f"(L1): hitch rate +-{m['hitch_rate_amplitude_deg_s']:.3g} deg/s, period {m['period_s']:.3g} s,\ncommand "
            f"{m['command_min_deg']:.3g} to {m['command_max_deg']:.3g} deg, at the rate limit on "
            f"{100 * m['share_of_ticks_at_rate_limit']:.1f} % of ticks;\nthe linear sampled loop is stable "
            f"(largest |z| = {m['sampled_loop_max_abs_z']:.5f}) and with the rate limit lifted the step settles "
            f"(+-{m['hitch_rate_amplitude_rate_limit_lifted_deg_s']:.1g} deg/s)")


@styled
def fig11(runs, theta_dss: float, u_kph: float, step_deg: float, out: Path, cycle=None) -> str:
    """Fig. 11: the step responses under the three schemes against the reference vehicle, and the rear-steer
    command; ``cycle`` (the L1 finding), if given, is stated in the title and the full-state legend."""
    plt = _plt()
    fig = plt.figure(figsize=(10, 10))
    gs = fig.add_gridspec(3, 2)
    axs = np.array([[fig.add_subplot(gs[i, j]) for j in range(2)] for i in range(2)])
    axc = fig.add_subplot(gs[2, :])
    ref = runs["full"]
    axs[0, 0].plot(ref.t, ref.x_ref[:, 0], "k--", lw=2, label="vehicle reference")
    axs[0, 1].plot(ref.t, np.degrees(ref.x_ref[:, 1]), "k--", lw=2, label="vehicle reference")
    for s, r in runs.items():
        lab = LABELS[s]
        if s == "full" and cycle is not None and cycle.holds:
            lab += ": rate-limit limit cycle (L1)"
        kw = dict(label=lab, color=COLORS[s])
        axs[0, 0].plot(r.t, r.x[:, 0], **kw)
        axs[0, 1].plot(r.t, np.degrees(r.x[:, 1]), **kw)
        axs[1, 0].plot(r.t, np.degrees(r.x[:, 2]), **kw)
        axs[1, 1].plot(r.t, np.degrees(r.x[:, 3]), **kw)
        axc.plot(r.t, np.degrees(r.delta_r), **kw)
    axs[1, 1].axhline(math.degrees(theta_dss), color="k", ls="--", lw=1, label="theta_dss (7)")
    for ax, yl in zip(list(axs.flat) + [axc], ["vehicle sideslip velocity v [m/s]", "vehicle yaw rate [deg/s]",
                                               "hitch-angle rate [deg/s]", "hitch angle [deg]",
                                               "rear-steer command [deg]"]):
        ax.set_xlabel("time [s]")
        ax.set_ylabel(yl)
        ax.grid(True, alpha=0.3)
    axc.set_title("the controller's rear-steer command (before the actuator's lag and limits)")
    axs[0, 1].legend()
    axs[1, 1].legend()
    title = f"Fig. 11: step steer {step_deg:g} deg at {u_kph:g} km/h, nonlinear model, controller at 1 kHz"
    if cycle is not None:
        title += "\n" + cycle_caption(cycle)
    fig.suptitle(title)
    return _save(fig, out, "fig11_control_time_response.png")


def _closed(p: Params, schedule: Optional[GainSchedule], u: float) -> np.ndarray:
    A, B = linear_model(p, u)
    Kx = loop_gain(schedule, u)[0]
    return A - np.outer(B[:, 1], Kx)


def _poles(p: Params, schedule: Optional[GainSchedule], us) -> np.ndarray:
    return np.array([np.linalg.eigvals(_closed(p, schedule, u)) for u in us])


def _trailer_poles(p: Params, schedule: Optional[GainSchedule], us) -> np.ndarray:
    """The trailer-mode pole at each speed (modal labels): the upper one of a pair, the slower of a split pair."""
    from .analysis import modal

    return np.array([modal(_closed(p, schedule, u)).mode("trailer") for u in us])


#: Speeds [km/h] whose trailer-mode pole carries a label in the zoom of Figs. 12, 13 (those of the figure's list).
LABEL_KPH = (10.0, 50.0, 80.0, 120.0)


def slow_window(trailer_poles: np.ndarray):
    """The zoom of Figs. 12, 13: (real-part limits, imaginary-part limits) holding every trailer-mode pole
    and the imaginary axis, with a margin of 8 % of the span."""
    re, im = trailer_poles.real, np.abs(trailer_poles.imag)
    x0, x1 = min(float(re.min()), 0.0), max(float(re.max()), 0.0)
    y1 = max(float(im.max()), 1.0)
    dx, dy = 0.08 * (x1 - x0), 0.08 * y1
    return (x0 - dx, x1 + dx), (-dy, y1 + dy)


@styled
def fig_poles(p: Params, curves: Dict[str, Optional[GainSchedule]], us, title: str, name: str, out: Path,
              bicycle: bool = False) -> str:
    """Figs. 12, 13: closed-loop poles over speed, all of them on the left (the zoom drawn as a box); the
    right panel zooms on the trailer mode, whose pole is labelled with the speed in km/h at the speeds
    :data:`LABEL_KPH` and joined over speed by a thin line, per curve."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.8))
    styles = {"open loop": "o", "vehicle": "^", "trailer": "^", "hitch_rate": "v"}
    trailer = {key: _trailer_poles(p, sch, us) for key, sch in curves.items()}
    (x0, x1), (y0, y1) = slow_window(np.concatenate(list(trailer.values())))
    kph = np.asarray(us) * 3.6
    for ax in axs:
        if bicycle:
            bp = np.array([np.linalg.eigvals(bicycle_model(p, u)[0]) for u in us])
            ax.plot(bp.real.ravel(), np.abs(bp.imag).ravel(), "ks", mfc="none", label="vehicle only")
        for key, sch in curves.items():
            P = _poles(p, sch, us)
            color = "0.55" if sch is None else COLORS.get(key, "k")
            lab = "open loop" if sch is None else LABELS.get(key, "hitch-angle-rate feedback only")
            ax.plot(P.real.ravel(), np.abs(P.imag).ravel(), styles.get(key if sch is not None else "open loop", "^"),
                    ls="none", color=color, mfc="none" if sch is None else color, label=lab)
        ax.axvline(0.0, color="0.5", lw=0.8)
        ax.set_xlabel("real part [1/s]")
        ax.set_ylabel("imaginary part [rad/s]")
        ax.grid(True, alpha=0.3)
    for key, sch in curves.items():
        z = trailer[key]
        color = "0.55" if sch is None else COLORS.get(key, "k")
        axs[1].plot(z.real, np.abs(z.imag), "-", color=color, lw=0.8)
        for k, v in enumerate(kph):
            if any(abs(v - w) < 1e-6 for w in LABEL_KPH):
                point_label(axs[1], f"{v:.0f}", (z[k].real, abs(z[k].imag)), color=color)
    axs[0].add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--", lw=0.8, color="k"))
    axs[1].set_xlim(x0, x1)
    axs[1].set_ylim(y0, y1)
    axs[0].set_title("all poles (dashed box: the zoom on the right)")
    axs[1].set_title("zoom on the trailer mode (labels: speed in km/h)")
    axs[0].legend()
    fig.suptitle(title)
    return _save(fig, out, name)


@styled
def fig_tradeoff(tables, out: Path) -> str:
    """Trailer damping against yaw-rate tracking error, one curve per scheme, the default marked."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, fam, what in zip(axs, ("rho", "phi"), ("control weight rho over 4 decades", "hitch-rate weight over 2 decades")):
        for s, T in tables.items():
            m = T["family"] == fam
            ax.plot(np.degrees(T["rms_yaw_rate_error"][m]), T["zeta_trailer"][m], "o-", color=COLORS[s], label=LABELS[s], ms=4)
            d = m & T["is_default"]
            ax.plot(np.degrees(T["rms_yaw_rate_error"][d]), T["zeta_trailer"][d], "*", color=COLORS[s], ms=14,
                    mec="k")
        ax.set_xscale("log")
        ax.set_xlabel("RMS yaw-rate tracking error in the 1 deg step [deg/s]")
        ax.set_title(what)
        ax.grid(True, alpha=0.3, which="both")
    axs[0].set_ylabel("trailer-mode damping ratio [-]")
    axs[0].legend()
    fig.suptitle("Trade-off at 120 km/h: trailer damping against tracking (star: default limits)")
    return _save(fig, out, "fig_tradeoff.png")


@styled
def stability_maps(p: Params, schedule: GainSchedule, name: str, out: Path, n: int = 9):
    """Critical speed over trailer mass and b2/l2, open loop and with the preset's controller held fixed.

    The trailer mass runs over 0.5 to 1.5 times the preset's (yaw inertia with the same radius of
    gyration), b2/l2 from -0.1 to 0.2 (hitch-to-axle length kept). Returns (file name, maps dict)."""
    plt = _plt()
    m2s = p.m2 * np.linspace(0.5, 1.5, n)
    fr = np.linspace(-0.1, 0.2, n)
    k2 = math.sqrt(p.Iz2 / p.m2)
    l2 = p.a2 + p.b2
    maps = {"open": np.empty((n, n)), "closed": np.empty((n, n))}
    for i, m2 in enumerate(m2s):
        for j, f in enumerate(fr):
            q = p.replace(m2=float(m2), Iz2=float(m2 * k2 * k2), b2=float(f * l2), a2=float(l2 - f * l2))
            maps["open"][i, j] = closed_loop_critical_speed(q, None, step=1.0 / 3.6) * 3.6
            maps["closed"][i, j] = closed_loop_critical_speed(q, schedule, step=1.0 / 3.6) * 3.6
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, key in zip(axs, ("open", "closed")):
        Z = np.where(np.isfinite(maps[key]), maps[key], 300.0)
        cs = ax.contourf(fr, m2s, Z, levels=np.arange(40, 310, 20), cmap="viridis", extend="both")
        ax.plot([p.b2 / l2], [p.m2], "r*", ms=12, label=name)
        ax.set_xlabel("b2 / l2 [-] (CG ahead of the axle / hitch-to-axle)")
        ax.set_title("open loop" if key == "open" else f"{schedule.scheme}-state controller designed for {name}, fixed")
    axs[0].set_ylabel("trailer mass m2 [kg]")
    axs[0].legend()
    fig.colorbar(cs, ax=axs, label="critical speed [km/h]; 300 = stable to 300 km/h")
    fig.suptitle(f"Critical speed of the linear loop over trailer mass and CG position ({name})")
    fname = _save(fig, out, f"fig_stability_map_closed_{name}.png")
    return fname, maps
