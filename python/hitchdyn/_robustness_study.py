"""The robustness part of the study (finding F17): the three rear-steer schemes of the control part,
designed for the study's set and held there, over trailers sampled by :func:`hitchdyn.robustness.montecarlo`
(the default :class:`~hitchdyn.robustness.Distribution`, the lane change on a dry road).

It draws the distribution of the closed-loop critical speed per scheme beside the open loop and
the peak hitch angle of each trailer's lane change under each scheme against the open loop's,
counts the trailers for which a scheme lowers the critical speed or raises the peak hitch angle,
and lists the ten worst trailers with their parameters.

F17's predicate and thresholds below were fixed before the study was first computed; nothing is
tuned to make it hold, and its numbers are reported as they come.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from . import _core
from ._control_study import SCHEMES3, make_setup
from ._figstyle import styled
from ._findings import Finding
from ._params import Params

#: Seed of the study's samples (any fixed value: the study is repeatable).
SEED = 17
#: F17: the largest share of sampled trailers for which a scheme may lower the critical speed of the
#: linear loop below the open loop's (1 %: a design that makes one trailer in a hundred snake earlier
#: is not robust)
LOWER_SHARE = 0.01
#: F17: the smallest share of sampled trailers whose lane change under a scheme ends Ok with the loop
#: stable at the trailer's speed
STABLE_SHARE = 0.99
#: F17: a scheme "raises the peak hitch angle" of a trailer when its lane change's peak exceeds the
#: open loop's by more than this factor (10 %: a difference a driver could feel, and above the
#: rounding of a comparison of two runs); the largest share of trailers for which it may
RAISE_FACTOR = 1.10
RAISE_SHARE = 0.05
#: Rows of the worst-trailer table.
WORST = 10
_COLORS = {"open": "0.3", "vehicle": "tab:blue", "trailer": "tab:red", "full": "tab:green"}


def _kph(v):
    return np.asarray(v, dtype=float) * 3.6


def _lowers(r: np.ndarray) -> np.ndarray:
    """The loop under the scheme loses stability at a lower speed than the open loop (inf: never)."""
    return r["critical_speed_closed"] < r["critical_speed_open"]


def _raises(r: np.ndarray, o: np.ndarray) -> np.ndarray:
    return r["peak_hitch_angle"] > RAISE_FACTOR * o["peak_hitch_angle"]


@styled
def figure(table: np.ndarray, out: Path, n: int) -> str:
    """The robustness figure: critical speeds per scheme (empirical distribution) and peak hitch angles."""
    from ._control_figs import _plt, _save

    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
    cap = 300.0
    for s in ("open",) + SCHEMES3:
        r = table[table["scheme"] == s]
        v = np.sort(np.minimum(_kph(r["critical_speed_closed"]), cap))
        frac = np.arange(1, v.size + 1) / v.size
        n_inf = int(np.sum(~np.isfinite(r["critical_speed_closed"])))
        axs[0].step(v, frac, where="post", color=_COLORS[s], label=f"{s} ({n_inf} of {v.size} stable to {cap:g} km/h)")
    axs[0].set_xlabel(f"critical speed of the linear loop [km/h] (stable throughout: drawn at {cap:g})")
    axs[0].set_ylabel("share of sampled trailers at or below [-]")
    axs[0].set_title("critical speed, the design held at the nominal")
    o = table[table["scheme"] == "open"]
    top = np.degrees(np.nanmax(table["peak_hitch_angle"])) if table.size else 1.0
    for s in SCHEMES3:
        r = table[table["scheme"] == s]
        axs[1].plot(np.degrees(o["peak_hitch_angle"]), np.degrees(r["peak_hitch_angle"]), ".", ms=3, color=_COLORS[s],
                    label=s)
    axs[1].plot([0, top], [0, top], "k--", lw=1, label="equal")
    axs[1].plot([0, top], [0, RAISE_FACTOR * top], "k:", lw=1, label=f"{RAISE_FACTOR:g} x open loop")
    axs[1].set_xlabel("peak hitch angle, open loop [deg]")
    axs[1].set_ylabel("peak hitch angle under the scheme [deg]")
    axs[1].set_title("lane change, saturating tyres, dry road")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle(f"Robustness over {n} sampled trailer loadings (hitchdyn.robustness defaults, seed {SEED})")
    return _save(fig, out, "fig_robustness.png")


def _worst_table(table: np.ndarray, ns: int) -> Tuple[str, List[int]]:
    """The ten worst trailers under full-state feedback: lowest closed-loop critical speed, then the
    largest peak hitch angle in the lane change; a markdown table with their parameters."""
    full = table[table["scheme"] == "full"]
    key = np.lexsort((-np.nan_to_num(full["peak_hitch_angle"], nan=np.inf), full["critical_speed_closed"]))
    worst = [int(full["sample"][k]) for k in key[:WORST]]
    head = ("| sample | m2 [kg] | Iz2 [kg m^2] | b2/l2 [-] | Cf [kN/rad] | Cr [kN/rad] | Ct [kN/rad] | u [km/h] | "
            "critical speed open / vehicle / trailer / full [km/h] | peak hitch angle open / vehicle / trailer / full [deg] | "
            "stable (full) |")
    lines = [head, "|" + "---|" * 11]
    for i in worst:
        rows = table[table["sample"] == i]
        by = {str(r["scheme"]): r for r in rows}
        f = by["full"]
        cs = " / ".join(f"{_kph(by[s]['critical_speed_closed']):.1f}" for s in ("open",) + SCHEMES3)
        ph = " / ".join(f"{math.degrees(by[s]['peak_hitch_angle']):.2f}" for s in ("open",) + SCHEMES3)
        lines.append(f"| {i} | {f['m2']:.0f} | {f['Iz2']:.0f} | {f['b2'] / (f['a2'] + f['b2']):.3f} | {f['Cf'] / 1e3:.1f} | "
                     f"{f['Cr'] / 1e3:.1f} | {f['Ct'] / 1e3:.1f} | {_kph(f['u']):.1f} | {cs} | {ph} | {bool(f['stable'])} |")
    return "\n".join(lines), worst


def finding17(table: np.ndarray, n: int, figures: List[str]) -> Finding:
    o = table[table["scheme"] == "open"]
    measured: Dict[str, float] = {"samples": float(n)}
    holds = True
    for s in SCHEMES3:
        r = table[table["scheme"] == s]
        lower = float(np.mean(_lowers(r)))
        raise_ = float(np.mean(_raises(r, o)))
        stable = float(np.mean(r["stable"]))
        ok = float(np.mean(r["status"] == int(_core.Status.Ok)))
        fin = np.isfinite(r["critical_speed_closed"])
        both = fin & np.isfinite(r["critical_speed_open"])
        gain = _kph(r["critical_speed_closed"][both]) - _kph(r["critical_speed_open"][both])
        either = float(np.mean(_lowers(r) | _raises(r, o)))
        measured.update({f"{s}_share_lowering_critical_speed": lower, f"{s}_share_raising_peak_hitch_angle": raise_,
                         f"{s}_share_lowering_or_raising": either,
                         f"{s}_share_stable": stable, f"{s}_share_lane_change_ok": ok,
                         f"{s}_share_stable_to_300kph": float(np.mean(~fin)),
                         f"{s}_critical_speed_min_kph": float(np.min(_kph(r["critical_speed_closed"]))),
                         f"{s}_critical_speed_gain_median_kph": float(np.median(gain)) if gain.size else math.nan,
                         f"{s}_hitch_damping_median": float(np.nanmedian(r["hitch_damping"]))
                         if np.any(np.isfinite(r["hitch_damping"])) else math.nan})
        holds &= lower <= LOWER_SHARE and stable >= STABLE_SHARE and raise_ <= RAISE_SHARE
    measured.update({"open_share_stable": float(np.mean(o["stable"])),
                     "open_critical_speed_min_kph": float(np.min(_kph(o["critical_speed_open"]))),
                     "open_critical_speed_median_kph": float(np.median(_kph(o["critical_speed_open"]))),
                     "open_share_lane_change_ok": float(np.mean(o["status"] == int(_core.Status.Ok))),
                     "resampled_draws": float(np.sum(o["resampled"]))})
    worst, _ = _worst_table(table, len(SCHEMES3) + 1)
    return Finding(
        id="F17",
        title="The nominal design is robust over the sampled trailer loadings (each scheme held at the nominal set)",
        predicate=f"for each of the three schemes, over the sampled trailers: the closed-loop critical speed below the "
                  f"open loop's for at most {100 * LOWER_SHARE:g} %, the lane change ending Ok with the loop stable at the "
                  f"trailer's speed for at least {100 * STABLE_SHARE:g} %, and the lane change's peak hitch angle above "
                  f"{RAISE_FACTOR:g} x the open loop's for at most {100 * RAISE_SHARE:g} %",
        measured=measured,
        holds=bool(holds),
        figures=figures,
        note="Samples: hitchdyn.robustness.montecarlo with the default Distribution (docs/robustness.md: trailer mass "
             "0.5-1.0 of the car's, yaw radius of gyration 1.2-2.2 m, nose load 4-10 %, tyre cornering stiffness per "
             "load x 0.73-1.27 on the trailer and on the car, 80-120 km/h), seed "
             f"{SEED}. The schedules are the control part's (default limits), designed for the study's set and held. "
             "Critical speeds: the linear loop from 10 to 300 km/h (0.25 km/h scan, bisected; inf = stable throughout); "
             "the lane change and the pulse steer: the exact model with saturating tyres on a dry road, 5 s at 1 ms, "
             "the controller at 1 kHz. Shares are of the samples; 'lowering' compares the closed loop's critical speed "
             "with the same trailer's open loop.\n\nThe ten worst trailers under full-state feedback (lowest closed-loop "
             "critical speed, then largest peak hitch angle in the lane change):\n\n" + worst)


#: The steps :func:`run` announces through its ``progress`` (a line each): the designs and the samples.
STEPS = 1


def run(p: Params, out_dir, n: int, progress: Optional[Callable[[str], None]] = None,
        executor=None) -> Tuple[List[Finding], List[str]]:
    """The robustness part for the parameter set ``p`` over ``n`` sampled trailers: F17 and its figure."""
    from .robustness import montecarlo

    say = progress if progress is not None else (lambda s: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say(f"  robustness: designs, then {n} sampled trailers x (open loop + {len(SCHEMES3)} schemes)")
    setup = make_setup(p, "default")
    table = montecarlo(p, [setup.schedules[s] for s in SCHEMES3], n, SEED, executor=executor, progress=False)
    fig = figure(table, out, n)
    return [finding17(table, n, [fig])], [fig]
