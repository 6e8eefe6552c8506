"""The study's figures of the linear model (3): root loci over speed, mass and CG position (Figs. 2, 4, 5),
the step steer (Fig. 3) and the stability map over the trailer's loading; findings F1-F5."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Tuple

import numpy as np

from . import analysis as an
from ._figstyle import styled
from ._findings import Finding
from ._model import deg, kph, simulate
from ._params import Params
from ._study_common import F1_NEAR, F3_OVERSHOOT, U_FIG2, U_FIG5, _monotone, _save


# --------------------------------------------------------------------------------- figures 2
@styled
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
@styled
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
    peak = float(np.max(np.abs(th)))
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
@styled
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


@styled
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


@styled
def _map(p: Params, out: Path) -> str:
    """A stability map over the trailer's loading: critical speed over mass x CG position (no finding)."""
    import matplotlib.pyplot as plt
    from . import plotting

    m2 = np.linspace(600.0, 3000.0, 25)
    fr = np.linspace(0.0, 0.3, 25)
    g = an.grid(p, "m2", m2, "b2/l2", fr, U_FIG2, scale_inertia1=True, critical=True, u_max=kph(250.0), progress=False)
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.4), layout="constrained")
    plotting.stability_map(g, axes[0], quantity="critical_speed")
    axes[0].set_title("critical speed of eq. (3), up to 250 km/h (blank: stable)")
    plotting.stability_map(g, axes[1], quantity="zeta_trailer")
    axes[1].set_title("trailer-mode damping at 120 km/h (black: zeta = 0)")
    for a in axes:
        a.set_xlabel("trailer CG position b2/l2 [-] (l2 fixed)")
        a.set_ylabel("trailer mass m2 [kg] (Iz2 in proportion)")
    return _save(fig, out, "map_trailer_loading.png")
