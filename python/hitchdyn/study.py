"""The parametric study of SAE 2003-01-1321 (Figs. 2-10) on any parameter set, as one call.

:func:`run` computes every figure (PNG) and checks every finding F1-F9 by a number, then writes
``report.md`` with the figures embedded, each finding's predicate and threshold, the measured
numbers and whether it holds, ending with the line ``"N of M findings reproduced"``. A finding
that does not hold is a result, not an error; an exception is raised only when a computation fails.

When the control part of the study is installed (``hitchdyn._control_study``), its findings and
figures are added to the report and the count.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import sys
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from . import analysis as an
from ._findings import Finding
from ._model import deg, equilibrium, kph, simulate
from ._params import Params, nominal

#: Speeds of the study (SI; named in km/h and mph as in the paper).
U_FIG2 = kph(120.0)
U_FIG5 = 70.0 * 0.44704  # 70 mph [m/s]
U_LOW = kph(15.0)
THETA_FIG10 = deg(28.0)

#: Thresholds of the findings, documented in the report.
F1_NEAR = 0.5          # |lambda_vehicle,combination - lambda_bicycle| / |lambda_bicycle| <= 0.5
F3_OVERSHOOT = 0.01    # hitch-angle overshoot above 1 % of its final value counts as oscillation
F7_SMALL = 0.10        # every pole moves by at most 10 % of its magnitude
F8_DB = 1.0            # largest Bode magnitude difference <= 1 dB
F8_STEP = 10.0         # largest step-response difference <= 10 % of the peak
F9_ERR = 10.0          # linear-model errors <= 10 % of the nonlinear model's peak


def _progress_default(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _save(fig, out: Path, name: str) -> str:
    import matplotlib.pyplot as plt

    fig.savefig(out / name, dpi=130)
    plt.close(fig)
    return name


def _monotone(y: np.ndarray, sign: int) -> bool:
    """Strictly monotone: sign = -1 decreasing, +1 increasing."""
    d = np.diff(np.asarray(y, dtype=float))
    return bool(np.all(sign * d > 0))


def _pair_ok(ev) -> bool:
    return all(np.isfinite(ev))


# --------------------------------------------------------------------------------- figures 2
def _fig2(p: Params, out: Path) -> Tuple[Finding, Finding, str]:
    import matplotlib.pyplot as plt

    speeds = np.linspace(kph(20.0), kph(160.0), 281)
    sw = an.speed_sweep(p, speeds)
    bic = an.speed_sweep(p, speeds, model="bicycle")
    fig, ax = plt.subplots(figsize=(7.0, 5.0), layout="constrained")
    from . import plotting

    plotting.root_locus(bic, ax, style=":", label="vehicle only: ")
    plotting.root_locus(sw, ax, mark=[kph(v) for v in (40, 80, 120, 160)], label="with trailer: ")
    ax.set_title("Fig. 2: poles over speed 20-160 km/h (eq. 3), vehicle only dotted")
    name = _save(fig, out, "fig2_root_locus_speed.png")

    # F1 at 120 km/h
    m = an.modes(p, U_FIG2, model="linear")
    mb = an.vehicle_modes(p, U_FIG2)
    lv, lt = m.mode("vehicle"), m.mode("trailer")
    lb = complex(max(mb.eigenvalues, key=lambda z: (z.imag, z.real)))
    near = abs(lv - lb) / abs(lb)
    zv, zt = m.damping_of("vehicle"), m.damping_of("trailer")
    wv, wt = abs(lv), abs(lt)
    f1 = Finding(
        id="F1", title="At 120 km/h the combination has a vehicle-mode pair near the vehicle-only pair, and a "
        "trailer-mode pair with lower damping ratio and lower natural frequency (Fig. 2)",
        predicate=f"|lambda_v - lambda_bicycle| / |lambda_bicycle| <= {F1_NEAR} and zeta_t < zeta_v and "
        "omega_n,t < omega_n,v (modes labelled by participation factors)",
        measured={"lambda_v_re": lv.real, "lambda_v_im": lv.imag, "lambda_bicycle_re": lb.real,
                  "lambda_bicycle_im": lb.imag, "relative_distance": near, "zeta_vehicle": zv, "zeta_trailer": zt,
                  "omega_n_vehicle_rad_s": wv, "omega_n_trailer_rad_s": wt},
        holds=bool(near <= F1_NEAR and zt < zv and wt < wv), figures=[name],
        note=f"The threshold {F1_NEAR} reads the paper's 'close to' loosely: the trailer pulls the vehicle pair "
        "toward the real axis; the relative distance is the number to judge.")

    # F2 over 60-120 km/h
    s2 = an.speed_sweep(p, np.linspace(kph(60.0), kph(120.0), 25))
    zv2, zt2 = s2.mode_pair("vehicle")[1], s2.mode_pair("trailer")[1]
    uv, ut = s2.mode_upper("vehicle"), s2.mode_upper("trailer")
    im_up = _monotone(ut.imag, +1) and _monotone(uv.imag, +1)
    re_shrink = _monotone(np.abs(ut.real), -1) and _monotone(np.abs(uv.real), -1)
    f2 = Finding(
        id="F2", title="Over 60-120 km/h higher speed raises the imaginary parts and shrinks the real parts: the "
        "damping ratio of both pairs falls monotonically (Fig. 2)",
        predicate="pair damping zeta_vehicle(u) and zeta_trailer(u) strictly decreasing on 25 speeds 60..120 km/h "
        "(imaginary-part rise and real-part shrink of the upper eigenvalues reported as 1/0)",
        measured={"zeta_vehicle_60": zv2[0], "zeta_vehicle_120": zv2[-1], "zeta_trailer_60": zt2[0],
                  "zeta_trailer_120": zt2[-1], "imag_parts_rise": float(im_up), "real_parts_shrink": float(re_shrink)},
        holds=bool(_monotone(zv2, -1) and _monotone(zt2, -1)), figures=[name],
        note="Pair damping: zeta = -(l1 + l2) / (2 sqrt(|l1 l2|)) over the pair's two eigenvalues, the damping "
        "ratio for a complex pair and > 1 for a pair split into two real poles, so it is continuous through a split.")
    return f1, f2, name


# --------------------------------------------------------------------------------- figure 3
def _fig3(p: Params, out: Path) -> Finding:
    import matplotlib.pyplot as plt

    u = U_FIG2
    d0 = deg(1.0)
    t = np.linspace(0.0, 8.0, 1601)
    r = simulate(p, u, np.zeros(4), t, [d0, 0.0, 0.0], model="linear", forces=False)
    veh = an.vehicle_step_response(p, u, t, amplitude=d0)
    m_c = an.step_metrics(t, r.state("r"))
    m_v = an.step_metrics(t, veh[1])
    th = r.state("theta")
    ph = r.state("phi")
    # oscillation: the hitch-angle rate reverses; count the reversals whose swing is >= 1 % of the peak
    ext = np.nonzero(np.sign(ph[1:]) != np.sign(ph[:-1]))[0] + 1
    swings = np.abs(np.diff(np.concatenate([[0.0], th[ext]])))
    reversals = int(np.sum(swings >= F3_OVERSHOOT * np.max(np.abs(th))))
    peak, final = float(np.max(np.abs(th))), float(abs(th[-1]))
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7.0, 6.0), layout="constrained")
    from . import plotting

    plotting.time_response(t, {"yaw rate, vehicle only": np.degrees(veh[1]),
                               "yaw rate, with trailer": np.degrees(r.state("r"))}, axes[0], ylabel="yaw rate [deg/s]")
    plotting.time_response(t, {"hitch angle [deg]": np.degrees(r.state("theta")),
                               "hitch-angle rate [deg/s]": np.degrees(r.state("phi"))}, axes[1],
                           ylabel="[deg], [deg/s]")
    axes[0].set_title("Fig. 3: 1 deg front step steer at 120 km/h (eq. 3 and eq. 4)")
    name = _save(fig, out, "fig3_step_steer.png")
    slower = m_c["rise_time"] > m_v["rise_time"] or m_c["settling_time"] > m_v["settling_time"]
    return Finding(
        id="F3", title="Towing slows the yaw-rate step response, and the hitch angle and its rate oscillate (Fig. 3)",
        predicate="(10-90 % rise time or 5 % settling time of r with trailer > vehicle alone) and the hitch angle "
        f"oscillates: its rate reverses at least twice, each swing >= {100 * F3_OVERSHOOT:g} % of the peak hitch "
        "angle; 1 deg front step at 120 km/h",
        measured={"rise_time_vehicle_s": m_v["rise_time"], "rise_time_combination_s": m_c["rise_time"],
                  "settling_time_vehicle_s": m_v["settling_time"], "settling_time_combination_s": m_c["settling_time"],
                  "hitch_angle_peak_deg": float(np.degrees(peak)), "hitch_angle_final_deg": float(np.degrees(th[-1])),
                  "hitch_rate_reversals": float(reversals)},
        holds=bool(slower and reversals >= 2), figures=[name],
        note="The hitch-angle overshoot relative to its final value is not used: at 120 km/h the steady hitch angle "
        "is near its sign change (F6), so that ratio is meaningless.")


# --------------------------------------------------------------------------------- figure 4, 5
def _fig4(p: Params, out: Path) -> Finding:
    import matplotlib.pyplot as plt
    from . import plotting

    m2 = np.linspace(1000.0, 4000.0, 61)
    sw = an.sweep(p, "m2", m2, u=U_FIG2, scale_inertia=True)
    fig, ax = plt.subplots(figsize=(7.0, 5.0), layout="constrained")
    plotting.root_locus(sw, ax, mark=[1000.0, 2000.0, 3000.0, 4000.0])
    ax.set_title("Fig. 4: poles over trailer mass 1000-4000 kg (Iz2 in proportion), 120 km/h")
    name = _save(fig, out, "fig4_root_locus_mass.png")
    wv = sw.mode_pair("vehicle")[0]
    wt, zt = sw.mode_pair("trailer")
    heavy = m2 > p.m1
    wt_falls = bool(heavy.sum() >= 2 and _monotone(wt[heavy], -1))
    v_split = [float(m2[k]) for k in range(m2.size) if np.all(sw.eigenvalues[k, sw.labels[k] == 0].imag == 0.0)]
    return Finding(
        id="F4", title="As m2 rises from 1000 to 4000 kg (Iz2 in proportion) the vehicle-mode natural frequency "
        "falls and the trailer mode's damping falls; for m2 > m1 the trailer-mode natural frequency falls (Fig. 4)",
        predicate="pair natural frequency omega_n,v strictly decreasing, zeta_t strictly decreasing over 61 masses, "
        "and omega_n,t strictly decreasing over the masses > m1; 120 km/h",
        measured={"omega_n_vehicle_1000kg": wv[0], "omega_n_vehicle_4000kg": wv[-1], "zeta_trailer_1000kg": zt[0],
                  "zeta_trailer_4000kg": zt[-1], "omega_n_trailer_at_m1": float(wt[heavy][0]) if heavy.any() else math.nan,
                  "omega_n_trailer_4000kg": wt[-1], "m1_kg": p.m1,
                  "vehicle_frequency_falls": float(_monotone(wv, -1)), "trailer_damping_falls": float(_monotone(zt, -1)),
                  "trailer_frequency_falls_above_m1": float(wt_falls),
                  "m2_vehicle_pair_real_from_kg": v_split[0] if v_split else math.nan},
        holds=bool(_monotone(wv, -1) and _monotone(zt, -1) and wt_falls), figures=[name],
        note="omega_n of a pair is sqrt(|l1 l2|), which stays continuous where the vehicle pair splits into two "
        "real poles (reported as m2_vehicle_pair_real_from_kg).")


def _fig5(p: Params, out: Path) -> Finding:
    import matplotlib.pyplot as plt
    from . import plotting

    fr = np.linspace(0.05, 0.95, 901)
    sw = an.sweep(p, "b2/l2", fr, u=U_FIG5)
    fig, ax = plt.subplots(figsize=(7.0, 5.0), layout="constrained")
    plotting.root_locus(sw, ax, mark=[0.05, 0.25, 0.5, 0.75, 0.95])
    ax.set_title("Fig. 5: poles over trailer CG position b2/l2 5-95 % (l2 fixed), 70 mph")
    name = _save(fig, out, "fig5_root_locus_cg.png")
    wt, zt = sw.mode_pair("trailer")
    real = np.abs(sw.eigenvalues.imag) == 0.0  # a real eigenvalue of a real matrix has Im exactly 0
    tmask = sw.labels == 1
    t_split = np.array([np.all(real[k, tmask[k]]) for k in range(fr.size)])
    v_split = np.array([np.all(real[k, ~tmask[k]]) for k in range(fr.size)])
    split_k = int(np.argmax(t_split)) if t_split.any() else None
    vsplit_k = int(np.argmax(v_split & ~v_split[0])) if (v_split & ~v_split[0]).any() else None
    unstable = np.max(sw.eigenvalues.real, axis=1) > 0
    unst_k = int(np.argmax(unstable)) if unstable.any() else None
    unst_label = ("trailer" if sw.labels[unst_k, int(np.argmax(sw.eigenvalues[unst_k].real))] == 1 else "vehicle") \
        if unst_k is not None else "none"
    # the pair that splits first into two real poles (either mode), and where a real pole goes unstable
    split_any = [k for k in range(fr.size) if (t_split[k] and not t_split[0]) or (v_split[k] and not v_split[0])]
    split_any_k = split_any[0] if split_any else None
    split_mode = ("trailer" if t_split[split_any_k] and not t_split[0] else "vehicle") if split_any_k is not None \
        else "none"
    real_unstable = unst_k is not None and abs(sw.eigenvalues[unst_k, int(np.argmax(sw.eigenvalues[unst_k].real))].imag) == 0.0
    end = unst_k if unst_k is not None else fr.size
    rises = end >= 2 and _monotone(zt[:end], +1) and _monotone(wt[:end], +1)
    splits_then_unstable = split_any_k is not None and real_unstable and unst_k >= split_any_k
    f = Finding(
        id="F5", title="At 70 mph, moving the trailer CG forward from b2/l2 = 5 % raises the trailer-mode damping and "
        "natural frequency, until for a very forward CG the pair splits into two real poles and one becomes "
        "unstable (Fig. 5)",
        predicate="zeta_t and omega_n,t (trailer pair) strictly increasing in b2/l2 from 5 % up to the b2/l2 where "
        "the combination becomes unstable (or 95 %); a pole pair splits into two real poles and one of them "
        "crosses into Re > 0 at some b2/l2 <= 95 % (grid of 0.1 %; modes labelled by participation factors)",
        measured={"zeta_trailer_5pct": zt[0], "omega_n_trailer_5pct": wt[0],
                  "zeta_trailer_at_end": zt[end - 1], "omega_n_trailer_at_end": wt[end - 1],
                  "trailer_increase_until_unstable": float(rises),
                  "b2_over_l2_split": fr[split_any_k] if split_any_k is not None else math.nan,
                  "split_pair_is_vehicle_mode": float(split_mode == "vehicle"),
                  "b2_over_l2_unstable": fr[unst_k] if unst_k is not None else math.nan,
                  "unstable_pole_is_real": float(bool(real_unstable)),
                  "unstable_pole_is_vehicle_mode": float(unst_label == "vehicle")},
        holds=bool(rises and splits_then_unstable), figures=[name],
        note="b2 is the distance CG to trailer axle (paper's definition), so a larger b2/l2 is a more forward CG. "
        "The paper names the pair that splits the vehicle directional-stability mode and puts the instability at "
        "b2 > 60-70 % of l2; the mode of the split pair is reported from participation factors.")
    return f


def _map(p: Params, out: Path) -> str:
    """A stability map over the trailer's loading: critical speed over mass x CG position (no finding)."""
    import matplotlib.pyplot as plt
    from . import plotting

    m2 = np.linspace(600.0, 3000.0, 25)
    fr = np.linspace(0.0, 0.3, 25)
    g = an.grid(p, "m2", m2, "b2/l2", fr, U_FIG2, scale_inertia1=True, critical=True, u_max=kph(250.0))
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.4), layout="constrained")
    plotting.stability_map(g, axes[0], quantity="critical_speed")
    axes[0].set_title("critical speed of eq. (3), up to 250 km/h (blank: stable)", fontsize=9)
    plotting.stability_map(g, axes[1], quantity="zeta_trailer")
    axes[1].set_title("trailer-mode damping at 120 km/h (black: zeta = 0)", fontsize=9)
    for a in axes:
        a.set_xlabel("trailer CG position b2/l2 [-] (l2 fixed)")
        a.set_ylabel("trailer mass m2 [kg] (Iz2 in proportion)")
    return _save(fig, out, "map_trailer_loading.png")


# --------------------------------------------------------------------------------- figures 6, 7
def _fig67(p: Params, out: Path) -> Finding:
    import matplotlib.pyplot as plt
    from . import plotting

    u6 = U_FIG2
    df = deg(np.linspace(0.0, 10.0, 21))
    e_f = an.equilibrium_map(p, u6, np.column_stack([df, 0 * df, 0 * df]))
    e_r = an.equilibrium_map(p, u6, np.column_stack([0 * df, df, 0 * df]))
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.4), layout="constrained")
    plotting.equilibrium_plot(df, e_f, axes[0], xlabel="front steer [deg]")
    plotting.equilibrium_plot(df, e_r, axes[1], xlabel="rear steer [deg]")
    axes[0].set_title("Fig. 6: steady states (A1) over front steer, 120 km/h", fontsize=9)
    axes[1].set_title("over rear steer, 120 km/h", fontsize=9)
    n6 = _save(fig, out, "fig6_equilibria_steer.png")

    speeds = np.linspace(kph(20.0), kph(160.0), 57)
    e_u = an.equilibrium_map(p, speeds, [deg(1.0), 0.0, 0.0])
    gain = np.array([an.hitch_angle_gain(p, u) for u in speeds])
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.4), layout="constrained")
    slow = speeds <= kph(120.0) + 1e-9
    for dd in (2.0, 4.0, 6.0, 8.0, 10.0):
        e = an.equilibrium_map(p, speeds[slow], [deg(dd), 0.0, 0.0])
        axes[0].plot(speeds[slow] * 3.6, np.degrees(e.x[:, 3]), "-", label=f"front steer {dd:g} deg")
        bad = e.ok & ~e.linear_tyres
        axes[0].plot(speeds[slow][bad] * 3.6, np.degrees(e.x[bad, 3]), "x", color="0.3", ms=4)
    axes[0].set_xlabel("speed [km/h]")
    axes[0].set_ylabel("steady hitch angle [deg]")
    axes[0].grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, title="x: beyond linear tyres", title_fontsize=7)
    axes[0].set_title("Fig. 7: steady hitch angle (A1), 2WS", fontsize=9)
    axes[1].plot(speeds * 3.6, gain, "-", color="tab:red", label="eq. (7), 2WS")
    axes[1].plot(speeds * 3.6, e_u.x[:, 3] / deg(1.0), "o", ms=3, color="k", label="(A1) equilibria, 1 deg")
    axes[1].axhline(0.0, color="0.5", lw=0.8)
    axes[1].set_xlabel("speed [km/h]")
    axes[1].set_ylabel("hitch angle per front steer [rad/rad]")
    axes[1].legend(fontsize=8)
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
        note="Points beyond the linear-tyre bounds (|alpha| > 4 deg or |ay| > 0.4 g) are marked by crosses.")


# --------------------------------------------------------------------------------- figure 8
def _match(prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
    import itertools

    best, bp = math.inf, None
    for perm in itertools.permutations(range(len(cur))):
        c = sum(abs(prev[i] - cur[j]) for i, j in enumerate(perm))
        if c < best:
            best, bp = c, perm
    return cur[list(bp)]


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
        except ValueError as e:
            if str(e).startswith("no equilibrium"):
                break
            raise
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
    fig, ax = plt.subplots(figsize=(7.0, 5.0), layout="constrained")
    for i in range(4):
        col = "tab:red" if lab[i] else "tab:blue"
        ax.plot(ev[:, i].real, ev[:, i].imag, "-", color=col, label=("trailer mode" if lab[i] else "vehicle mode")
                if ev0[i].imag > 0 else None)
        ax.plot(ev[0, i].real, ev[0, i].imag, "o", color=col, ms=4)
        ax.plot(ev[-1, i].real, ev[-1, i].imag, "s", color=col, ms=4)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.set_title(f"Fig. 8: poles of (A1) linearized at equilibria, front steer 0-{np.degrees(used[-1]):.2g} deg, "
                 "120 km/h (o: 0, square: largest)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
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
        "tyres, so the equilibria at large steer are far beyond the 0.4 g bound: this checks the model, not a car.")


# --------------------------------------------------------------------------------- figure 9
def _has_equilibrium(p: Params, u: float, d: float) -> bool:
    try:
        equilibrium(p, u, [d, 0.0, 0.0], model="nonlinear")
        return True
    except ValueError as e:
        if str(e).startswith("no equilibrium"):
            return False
        raise


def _largest_steer(p: Params, u: float, dmax: float) -> float:
    """dmax if (A1) has a steady state there on the physical branch, else (bisection) the largest such steer."""
    if _has_equilibrium(p, u, dmax):
        return dmax
    lo, hi = 0.0, dmax
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _has_equilibrium(p, u, mid) else (lo, mid)
    return lo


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
        axes[0].set_title(f"Fig. 9: Bode of {out_name} from front steer, 120 km/h (A1 linearized)", fontsize=9)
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
    ax.set_title("Fig. 9: step responses at the two operating points, 120 km/h", fontsize=9)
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
        except ValueError:
            th = math.inf
        lo, hi = (mid, hi) if th < theta else (lo, mid)
    return 0.5 * (lo + hi)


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
    axes[0].set_title(f"Fig. 10: {np.degrees(d):.1f} deg front step at 15 km/h", fontsize=9)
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


# --------------------------------------------------------------------------------- report
def _fmt(v: float) -> str:
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.6g}"


def write_report(findings: List[Finding], figures: List[str], out: Path, p: Params, title: str,
                 failed: Optional[str] = None) -> Path:
    """Write ``report.md``: the parameter set, every finding with its predicate, numbers and result,
    the figures, and the closing line ``"N of M findings reproduced"``."""
    lines = [f"# {title}", "", "The parametric study of SAE 2003-01-1321 (Deng & Kang, 2003), Figs. 2-10, "
             "computed by hitchdyn on the parameter set below (SI units).", "", "| field | value |", "|---|---|"]
    lines += [f"| {k} | {v:g} |" for k, v in p.to_dict().items()]
    lines += ["", "## Findings", ""]
    for f in findings:
        lines += [f"### {f.id}: {'holds' if f.holds else 'does not hold'}", "", f.title, "",
                  f"*Predicate:* {f.predicate}", "", "| measured | value |", "|---|---|"]
        lines += [f"| {k} | {_fmt(v)} |" for k, v in f.measured.items()]
        lines += ["", f"*Result:* {'holds' if f.holds else 'does not hold'}."]
        if f.note:
            lines += ["", f.note]
        lines += [""] + [f"![{fig}]({fig})" for fig in f.figures] + [""]
    shown = {fig for f in findings for fig in f.figures}
    extra = [fig for fig in figures if fig not in shown]
    if extra:
        lines += ["## Other figures", ""] + [f"![{fig}]({fig})" for fig in extra] + [""]
    if failed:
        lines += ["## Computation failure", "", f"**{failed}**; its findings are missing from the count.", ""]
    n = sum(1 for f in findings if f.holds)
    lines += [f"{n} of {len(findings)} findings reproduced"]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def run(p: Optional[Params] = None, out_dir="study", progress: Optional[Callable[[str], None]] = None,
        control: bool = True) -> Tuple[List[Finding], Path]:
    """Run the whole study and write the figures and ``report.md`` into ``out_dir``.

    Parameters
    ----------
    p : Params, optional
        The parameter set (default :func:`hitchdyn.nominal`).
    out_dir : path
        Output directory (created).
    progress : callable, optional
        Called with one line per step (default: print to stderr).
    control : bool
        Include the control part when it is installed.

    Returns
    -------
    findings : list of Finding
    report : Path
    """
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo") and "inline" not in \
            matplotlib.get_backend().lower():
        matplotlib.use("Agg")
    p = nominal() if p is None else p
    if not isinstance(p, Params):
        raise TypeError(f"p must be a hitchdyn.Params, got {type(p).__name__}")
    progress = _progress_default if progress is None else progress
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    steps = [("Fig. 2: root locus over speed (F1, F2)", lambda: _fig2(p, out)[:2]),
             ("Fig. 3: step steer (F3)", lambda: [_fig3(p, out)]),
             ("Fig. 4: trailer mass sweep (F4)", lambda: [_fig4(p, out)]),
             ("Fig. 5: trailer CG sweep (F5)", lambda: [_fig5(p, out)]),
             ("Stability map over trailer mass and CG position", lambda: extra.append(_map(p, out)) or []),
             ("Figs. 6, 7: equilibria (F6)", lambda: [_fig67(p, out)]),
             ("Fig. 8: poles at equilibria (F7)", lambda: [_fig8(p, out)]),
             ("Fig. 9: Bode and step at two operating points (F8)", lambda: [_fig9(p, out)]),
             ("Fig. 10: large hitch angle at low speed (F9)", lambda: [_fig10(p, out)])]
    findings: List[Finding] = []
    extra: List[str] = []
    for k, (what, fn) in enumerate(steps, 1):
        progress(f"[{k}/{len(steps)}] {what}")
        findings += fn()
    figures = [fig for f in findings for fig in f.figures] + extra
    failure: Optional[BaseException] = None
    if control and importlib.util.find_spec("hitchdyn._control_study") is not None:
        progress("[+] control part")
        try:
            mod = importlib.import_module("hitchdyn._control_study")
            cf, cfig = mod.run(p, out, progress)
            findings += list(cf)
            figures += list(cfig)
        except Exception as e:  # the report is still written, then the failure is raised
            failure = e
    report = write_report(findings, figures, out, p, "hitchdyn study report",
                          failed=None if failure is None else f"the control part failed: {type(failure).__name__}: {failure}")
    if failure is not None:
        raise failure
    n = sum(1 for f in findings if f.holds)
    progress(f"{n} of {len(findings)} findings reproduced; report: {report}")
    return findings, report
