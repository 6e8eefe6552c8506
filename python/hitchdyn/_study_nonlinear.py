"""The study's figures of the nonlinear models: steady states (Figs. 6, 7), poles at the equilibria (Fig. 8),
responses at two operating points (Fig. 9) and the large hitch angle at low speed (Fig. 10); findings F6-F9."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Dict

import numpy as np

from . import analysis as an
from ._equilibria import LINEAR_TYRE_AY, LINEAR_TYRE_SLIP, _linear_tyre_exit
from ._errors import NoEquilibriumError
from ._figstyle import styled
from ._findings import Finding
from ._model import deg, equilibrium, kph, simulate
from ._params import Params
from ._study_common import F7_SMALL, F8_DB, F8_STEP, F9_ERR, THETA_FIG10, U_FIG2, U_LOW, _monotone, _save


# --------------------------------------------------------------------------------- figures 6, 7
@styled
def _fig67(p: Params, out: Path) -> Finding:
    import matplotlib.pyplot as plt
    from . import plotting

    u6 = U_FIG2
    df = deg(np.linspace(0.0, 10.0, 21))
    e_f = an.equilibrium_map(p, u6, np.column_stack([df, 0 * df, 0 * df]))
    e_r = an.equilibrium_map(p, u6, np.column_stack([0 * df, df, 0 * df]))
    # the figure draws the same branch on a finer grid near zero, where it is within the linear-tyre bounds
    dplot = np.union1d(df, deg(np.linspace(0.0, 2.0, 81)))
    p_f = an.equilibrium_map(p, u6, np.column_stack([dplot, 0 * dplot, 0 * dplot]))
    p_r = an.equilibrium_map(p, u6, np.column_stack([0 * dplot, dplot, 0 * dplot]))
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 5.8), layout="constrained")
    plotting.equilibrium_plot(dplot, p_f, axes[0], xlabel="front steer [deg]", physical=True)
    plotting.equilibrium_plot(dplot, p_r, axes[1], xlabel="rear steer [deg]", physical=True)
    axes[0].set_title("Fig. 6: steady states (A1) over front steer, 120 km/h, within the linear-tyre range")
    axes[1].set_title("over rear steer, 120 km/h, within the linear-tyre range")
    for a in axes:  # below the axes: the branch fills them
        a.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13))
    n6 = _save(fig, out, "fig6_equilibria_steer.png")

    speeds = np.linspace(kph(20.0), kph(160.0), 57)
    e_u = an.equilibrium_map(p, speeds, [deg(1.0), 0.0, 0.0])
    gain = np.array([an.hitch_angle_gain_at_ratio(p, u) for u in speeds])
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 4.6), layout="constrained")
    slow = speeds <= kph(120.0) + 1e-9
    phys_x, phys_y, bad_x, bad_y, n_bad, n_all = [], [], [], [], 0, 0
    for dd in (2.0, 4.0, 6.0, 8.0, 10.0):
        e = an.equilibrium_map(p, speeds[slow], [deg(dd), 0.0, 0.0])
        th = np.degrees(e.x[:, 3])
        (ln,) = axes[0].plot(speeds[slow] * 3.6, th, "-", label=f"front steer {dd:g} deg")
        bad = e.ok & ~e.linear_tyres
        axes[0].plot(speeds[slow][bad] * 3.6, th[bad], "x", color="0.3", ms=4)
        ub = _linear_tyre_exit(speeds[slow] * 3.6, e)
        if np.isfinite(ub):
            axes[0].plot([ub], [np.interp(ub, speeds[slow] * 3.6, th)], "D", color=ln.get_color(), ms=5, mec="k")
        phys_x += list(speeds[slow][e.linear_tyres] * 3.6)
        phys_y += list(th[e.linear_tyres])
        bad_x += list(speeds[slow][bad] * 3.6)
        bad_y += list(th[bad])
        n_bad, n_all = n_bad + int(bad.sum()), n_all + int(e.ok.sum())
    axes[0].plot([], [], "D", color="w", mec="k", ms=5, label="leaves the linear-tyre range")
    n_out = n_bad
    if phys_x:
        xl, xh, yl, yh = min(phys_x), max(phys_x), min(phys_y), max(phys_y)
        pad_x, pad_y = 0.04 * max(xh - xl, 1.0), 0.06 * max(yh - yl, 0.1)
        axes[0].set_xlim(xl - pad_x, xh + pad_x)
        axes[0].set_ylim(yl - pad_y, yh + pad_y)
        bx, by = np.array(bad_x), np.array(bad_y)
        n_out = int(np.sum((bx < xl - pad_x) | (bx > xh + pad_x) | (by < yl - pad_y) | (by > yh + pad_y)))
    axes[0].plot([], [], "x", color="0.3", ms=4,
                 label=f"past it: {n_bad} of {n_all} points,\n{n_out} of them outside the axes")
    axes[0].set_xlabel("speed [km/h]")
    axes[0].set_ylabel("steady hitch angle [deg]")
    axes[0].grid(True, alpha=0.3)
    axes[0].legend(title=f"linear tyres: |alpha| <= {np.degrees(LINEAR_TYRE_SLIP):g} deg,\n|ay| <= {LINEAR_TYRE_AY / 9.81:g} g",
                   loc="upper left", bbox_to_anchor=(1.02, 1.0))
    axes[0].set_title("Fig. 7: steady hitch angle (A1), 2WS, within the linear-tyre range")
    lin_u = e_u.ok & e_u.linear_tyres
    axes[1].plot(speeds * 3.6, gain, "-", color="tab:red", label="eq. (7), 2WS")
    axes[1].plot(speeds[lin_u] * 3.6, e_u.x[lin_u, 3] / deg(1.0), "o", ms=3, color="k", label="(A1) equilibria, 1 deg")
    axes[1].plot(speeds[~lin_u] * 3.6, e_u.x[~lin_u, 3] / deg(1.0), "x", ms=4, color="k",
                 label="(A1) equilibria, 1 deg, past the linear-tyre range")
    axes[1].axhline(0.0, color="0.5", lw=0.8)
    axes[1].set_xlabel("speed [km/h]")
    axes[1].set_ylabel("hitch angle per front steer [rad/rad]")
    axes[1].legend()
    axes[1].grid(True, alpha=0.3)
    n7 = _save(fig, out, "fig7_equilibria_speed.png")

    sign = np.sign(gain)
    change = np.nonzero(sign[1:] != sign[:-1])[0]
    if change.size:
        k = int(change[0])
        # linear interpolation of the zero of the gain between the two speeds
        u0 = speeds[k] - gain[k] * (speeds[k + 1] - speeds[k]) / (gain[k + 1] - gain[k])
        seg = slice(0, k + 1)
    else:
        u0 = math.nan
        seg = slice(0, speeds.size)
    shrinks = _monotone(np.abs(gain[seg]), -1)
    nl_dev = float(np.nanmax(np.abs(e_u.x[:, 3] / deg(1.0) - gain)))
    return Finding(
        id="F6", title="The magnitude of the steady hitch angle per unit steer (2WS) shrinks as speed rises from "
        "20 km/h, up to the speed where it changes sign, if it does (Figs. 6, 7)",
        predicate="|theta_ss/delta_f| of eq. (7) strictly decreasing on 57 speeds from 20 km/h to the sign change "
        "(or 160 km/h)",
        measured={"gain_20kmh": gain[0], "gain_160kmh": gain[-1],
                  "sign_change_kmh": u0 * 3.6 if np.isfinite(u0) else math.nan,
                  "max_gap_A1_vs_eq7_rad_per_rad": nl_dev,
                  "linear_tyre_points_fig6_front": float(e_f.linear_tyres.sum()), "points_fig6_front": float(df.size)},
        holds=bool(shrinks), figures=[n6, n7],
        note="Points beyond the linear-tyre bounds (|alpha| > 4 deg or |ay| > 0.4 g) are marked by crosses; Figs. 6 "
        "and 7 (left) set their axes from the points within the bounds, and their legends count those past them.")


# --------------------------------------------------------------------------------- figure 8
def _match(prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
    import itertools

    best, bp = math.inf, None
    for perm in itertools.permutations(range(len(cur))):
        c = sum(abs(prev[i] - cur[j]) for i, j in enumerate(perm))
        if c < best:
            best, bp = c, perm
    return cur[list(bp)]


def _fig8_draw(p: Params, u: float, ev: np.ndarray, lab: np.ndarray, used: np.ndarray, axes) -> None:
    """Fig. 8's panels (vehicle mode, trailer mode; the upper pole): the axes hold the poles at the steers
    within the linear-tyre range (solid, on a fine grid of its own), where the branch leaves it (diamond), and
    the track past it (dashed, the finding's grid out to its largest steer: the square) running off the axes."""
    from matplotlib.ticker import MaxNLocator

    em0 = an.equilibrium_map(p, u, np.column_stack([deg(np.linspace(0.0, 2.0, 161)), np.zeros(161), np.zeros(161)]))
    d_exit = _linear_tyre_exit(em0.delta[:, 0], em0)
    if not np.isfinite(d_exit):  # within the range on the whole grid (or not at 0): the finding's steers
        d_exit = float(used[-1])
    fine = np.linspace(0.0, min(d_exit, float(used[-1])), 25)
    for ax, mode, col in zip(axes, ("vehicle", "trailer"), ("tab:blue", "tab:red")):
        seg = []
        for d in fine:
            xe = equilibrium(p, u, [d, 0.0, 0.0], model="nonlinear")
            seg.append(an.modes(p, u, xe, [d, 0.0, 0.0], model="nonlinear").mode(mode))
        seg = np.array(seg)
        i = int(np.argmax(np.where(lab == (1 if mode == "trailer" else 0), ev[0].imag, -np.inf)))
        track = ev[:, i]
        ax.plot(track.real, track.imag, "--", color=col, lw=0.9,
                label=f"past the range, to {np.degrees(used[-1]):.3g} deg (square: {track[-1].real:.3g} "
                      f"{track[-1].imag:+.3g}j), off the axes")
        ax.plot(seg.real, seg.imag, "-", color=col, lw=2.0,
                label=f"front steer 0-{np.degrees(fine[-1]):.2g} deg, within the range:\n"
                      f"moves by {100 * np.max(np.abs(seg - seg[0])) / abs(seg[0]):.2g} % of |lambda|")
        ax.plot(seg[0].real, seg[0].imag, "o", color=col, ms=5, label="straight running")
        ax.plot(seg[-1].real, seg[-1].imag, "D", color=col, mec="k", ms=5, label="leaves the linear-tyre range")
        ax.plot(track[-1].real, track[-1].imag, "s", color=col, ms=5)
        x0, x1, y0, y1 = seg.real.min(), seg.real.max(), seg.imag.min(), seg.imag.max()
        span = max(x1 - x0, y1 - y0)
        pad = 0.25 * span if span > 0 else 1e-3 * abs(seg[0])
        ax.set_xlim(x0 - pad, x1 + pad)
        ax.set_ylim(y0 - pad, y1 + pad)
        ax.set_xlabel("real part [1/s]")
        ax.set_ylabel("imaginary part [rad/s]")
        ax.ticklabel_format(useOffset=False)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.set_title(f"{mode} mode (upper pole)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13))


@styled
def _fig8(p: Params, out: Path) -> Finding:
    import matplotlib.pyplot as plt

    u = U_FIG2
    steer = deg(np.linspace(0.0, 10.0, 41))
    base = an.modes(p, u, model="nonlinear")
    ev0 = base.eigenvalues
    lab = np.array([1 if s == "trailer" else 0 for s in base.labels])
    tracks, used = [ev0], [0.0]
    xe_last = np.zeros(4)
    prev = ev0
    for d in steer[1:]:
        try:
            xe = equilibrium(p, u, [d, 0.0, 0.0], model="nonlinear")
        except NoEquilibriumError:
            break
        cur = _match(prev, an.modes(p, u, xe, [d, 0.0, 0.0], model="nonlinear").eigenvalues)
        tracks.append(cur)
        used.append(d)
        xe_last = xe
        prev = cur
    ev = np.array(tracks)
    used = np.array(used)
    move = np.abs(ev - ev0) / np.abs(ev0)
    dre_v = ev[-1, lab == 0].real.mean() - ev0[lab == 0].real.mean()
    dre_t = ev[-1, lab == 1].real.mean() - ev0[lab == 1].real.mean()
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 5.8), layout="constrained")
    _fig8_draw(p, u, ev, lab, used, axes)
    fig.suptitle("Fig. 8: poles of (A1) linearized at the equilibria within the linear-tyre range, 120 km/h")
    name = _save(fig, out, "fig8_poles_equilibria.png")
    return Finding(
        id="F7", title="At 120 km/h, linearizing at the equilibria for front steer 0-10 deg (within the physical "
        "branch) moves every pole by only a small fraction of its magnitude, and the two pairs' real parts move in "
        "opposite directions (Fig. 8)",
        predicate=f"max |lambda(delta) - lambda(0)| / |lambda(0)| <= {F7_SMALL} and sign(dRe vehicle) != "
        "sign(dRe trailer) at the largest steer on the branch",
        measured={"largest_steer_on_branch_deg": float(np.degrees(used[-1])), "max_relative_move": float(move.max()),
                  "ay_at_largest_steer_g": float(u * xe_last[1] / 9.81),
                  "dRe_vehicle_1_s": float(dre_v), "dRe_trailer_1_s": float(dre_t)},
        holds=bool(move.max() <= F7_SMALL and np.sign(dre_v) * np.sign(dre_t) < 0), figures=[name],
        note="Steers past the fold of the physical branch have no steady state and are left out. (A1) has linear "
        "tyres, so the equilibria at large steer are far beyond the 0.4 g bound: this checks the model, not a car. Fig. 8's axes hold the poles "
        "within the linear-tyre range; the tracks past it (dashed) run off them to the largest steer (square).")


# --------------------------------------------------------------------------------- figure 9
def _has_equilibrium(p: Params, u: float, d: float) -> bool:
    try:
        equilibrium(p, u, [d, 0.0, 0.0], model="nonlinear")
        return True
    except NoEquilibriumError:
        return False


def _largest_steer(p: Params, u: float, dmax: float) -> float:
    """dmax if (A1) has a steady state there on the physical branch, else (bisection) the largest such steer."""
    if _has_equilibrium(p, u, dmax):
        return dmax
    lo, hi = 0.0, dmax
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _has_equilibrium(p, u, mid) else (lo, mid)
    return lo


@styled
def _fig9(p: Params, out: Path) -> Finding:
    import matplotlib.pyplot as plt
    from . import plotting

    u = U_FIG2
    de = np.array([_largest_steer(p, u, deg(10.0)), 0.0, 0.0])
    xe = equilibrium(p, u, de, model="nonlinear")
    ay_g = float(u * xe[1] / 9.81)
    w = np.logspace(-1, 2, 400)
    resp = {}
    for key, (x, d) in {"straight": (None, None), "turn": (xe, de)}.items():
        resp[key] = an.frequency_response(p, u, w, x, d, model="nonlinear")
    t = np.linspace(0.0, 6.0, 601)
    steps = {k: an.step_response(p, u, t, *( (None, None) if k == "straight" else (xe, de)), model="nonlinear")
             for k in ("straight", "turn")}
    labels = ["straight running", f"turn, front steer {np.degrees(de[0]):.1f} deg (theta = {np.degrees(xe[3]):.1f} deg)"]
    names = []
    measured: Dict[str, float] = {"turn_theta_deg": float(np.degrees(xe[3])), "turn_delta_f_deg": float(np.degrees(de[0])),
                                  "turn_ay_g": ay_g}
    worst_db, worst_step = 0.0, 0.0
    for out_name in ("r2", "theta"):
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.0), layout="constrained")
        plotting.bode_plot([resp["straight"], resp["turn"]], out_name, axes, labels=labels)
        axes[0].set_title(f"Fig. 9: Bode of {out_name} from front steer, 120 km/h (A1 linearized)")
        names.append(_save(fig, out, f"fig9_bode_{out_name}.png"))
        ddb = float(np.max(np.abs(resp["straight"].magnitude_db(out_name) - resp["turn"].magnitude_db(out_name))))
        ys, yt = steps["straight"].output(out_name), steps["turn"].output(out_name)
        dst = float(100 * np.max(np.abs(ys - yt)) / np.max(np.abs(ys)))
        measured[f"max_dB_difference_{out_name}"] = ddb
        measured[f"max_step_difference_{out_name}_percent_of_peak"] = dst
        worst_db, worst_step = max(worst_db, ddb), max(worst_step, dst)
    fig, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
    series = {}
    for k, lab in zip(("straight", "turn"), labels):
        series[f"trailer yaw rate [deg/s per deg], {lab}"] = steps[k].output("r2")
        series[f"hitch angle [deg per deg], {lab}"] = steps[k].output("theta")
    plotting.time_response(t, series, ax, ylabel="response to a unit front-steer step", styles=["-", "-", "--", "--"])
    ax.set_title("Fig. 9: step responses at the two operating points, 120 km/h")
    names.append(_save(fig, out, "fig9_step.png"))
    return Finding(
        id="F8", title="The Bode plots and step responses at the two operating points differ only slightly (Fig. 9)",
        predicate=f"largest |magnitude difference| <= {F8_DB} dB over 0.016-16 Hz and largest step-response "
        f"difference <= {F8_STEP} % of the peak, for r2 and theta; (A1) linearized at straight running and at the "
        "equilibrium for the largest front steer of Fig. 8 (10 deg, or the fold if it comes first), 120 km/h",
        measured=measured, holds=bool(worst_db <= F8_DB and worst_step <= F8_STEP), figures=names,
        note="The turn's lateral acceleration is far beyond the linear-tyre bound of 0.4 g: the check is about the "
        "model's nonlinearity in theta, which is all (A1) has.")


# --------------------------------------------------------------------------------- figure 10
def _steer_for_theta(p: Params, u: float, theta: float) -> float:
    lo, hi = 0.0, deg(60.0)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        try:
            th = -equilibrium(p, u, [mid, 0.0, 0.0], model="nonlinear")[3]
        except NoEquilibriumError:  # past the fold (or the hitch-angle limit): beyond any target
            th = math.inf
        lo, hi = (mid, hi) if th < theta else (lo, mid)
    return 0.5 * (lo + hi)


@styled
def _fig10(p: Params, out: Path) -> Finding:
    import matplotlib.pyplot as plt
    from . import plotting

    u = U_LOW
    d = _steer_for_theta(p, u, THETA_FIG10)
    t = np.linspace(0.0, 12.0, 1201)
    runs = {m: simulate(p, u, np.zeros(4), t, [d, 0.0, 0.0], model=m, forces=False) for m in ("linear", "nonlinear", "exact")}
    for m, r in runs.items():
        if not r.ok:
            raise RuntimeError(f"Fig. 10: the {m} model stopped early: {r.status}")
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 4.2), layout="constrained")
    plotting.time_response(t, {m: np.degrees(r.state("r")) for m, r in runs.items()}, axes[0], ylabel="yaw rate [deg/s]",
                           styles=["-", "--", ":"])
    plotting.time_response(t, {m: np.degrees(r.state("theta")) for m, r in runs.items()}, axes[1],
                           ylabel="hitch angle [deg]", styles=["-", "--", ":"])
    plotting.trajectory(list(runs.values()), axes[2], labels=list(runs))
    axes[0].set_title(f"Fig. 10: {np.degrees(d):.1f} deg front step at 15 km/h")
    name = _save(fig, out, "fig10_large_hitch_angle.png")
    measured: Dict[str, float] = {"delta_f_deg": float(np.degrees(d)),
                                  "theta_ss_nonlinear_deg": float(np.degrees(runs["nonlinear"].state("theta")[-1]))}
    worst = 0.0
    for ref in ("nonlinear", "exact"):
        for s in ("r", "theta"):
            yl, yr = runs["linear"].state(s), runs[ref].state(s)
            peak = np.max(np.abs(yr))
            e_peak = 100 * abs(np.max(np.abs(yl)) - peak) / peak
            e_ss = 100 * abs(yl[-1] - yr[-1]) / peak
            e_max = 100 * np.max(np.abs(yl - yr)) / peak
            measured[f"{s}_peak_error_vs_{ref}_percent"] = float(e_peak)
            measured[f"{s}_steady_error_vs_{ref}_percent"] = float(e_ss)
            measured[f"{s}_max_error_vs_{ref}_percent"] = float(e_max)
            worst = max(worst, e_peak, e_ss)
    measured["theta_ss_exact_deg"] = float(np.degrees(runs["exact"].state("theta")[-1]))
    measured["theta_ss_linear_deg"] = float(np.degrees(runs["linear"].state("theta")[-1]))
    return Finding(
        id="F9", title="At low speed with about 28 deg of steady hitch angle, the linear model's yaw rate and hitch "
        "angle match the nonlinear models' closely (Fig. 10)",
        predicate=f"peak and steady-state errors of the linear model's r and theta <= {F9_ERR} % of the reference "
        "peak, against the paper's nonlinear model (A1) and the exact planar model; step at 15 km/h",
        measured=measured, holds=bool(worst <= F9_ERR), figures=[name],
        note="The steer is chosen (by bisection on the A1 equilibrium) for a 28 deg steady hitch angle.")
