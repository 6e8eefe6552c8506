"""The estimation part of the study (findings F14-F16): the rear-steer controller on the estimate
of the Kalman filter of :mod:`hitchdyn.estimation` against the same controller on the true state.

* F14: vehicle-state feedback (eq. 10) on the estimate from the vehicle's own sensors (yaw gyro,
  lateral accelerometer, steer and speed: the sideslip, the hitch rate and angle and both sensor
  biases estimated): yaw-rate tracking in the 1 deg step of Fig. 11 and the trailer damping after a
  kick;
* F15: full-state feedback (eq. 12) with a hitch-angle sensor added: the RMS estimation error per
  state, the loss in the quadratic cost (8), and the filter's NEES on the nonlinear plant;
* F16: gain, phase and delay margins at the rear-steer input of state feedback against estimator +
  state feedback (the LQG loop), at 120 km/h, on the filter's discrete linear model
  (:mod:`hitchdyn._estimation_loops`).

Every run is on the nonlinear model with the C++ chain plant -> sensors -> estimator -> controller
-> actuator at 1 kHz (:func:`hitchdyn.estimation.simulate_closed_loop_estimated`), the default
actuator; the true-state loop is :func:`hitchdyn.simulate_closed_loop` with the same controller and
actuator. Each predicate is fixed here before it is computed; the numbers are reported as they come.
"""

from __future__ import annotations

import math
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np
from scipy import stats

from . import _control_targets as targets
from . import _core
from ._control_study import DZETA_SLIGHT, STEP_DEG, TS, U_DESIGN_KPH, schedule_speeds
from ._estimation_loops import (continuous_loop, loop_margins, lqg_loop, pair_damping, state_feedback_loop,
                                step_cost_of_run)
from ._findings import Finding
from ._model import kph, linear_model
from ._params import Params
from .control import design as control_design
from .control import design_schedule as gain_schedule
from .control import Actuator, simulate_closed_loop
from .estimation import (SENSOR_NAMES, Estimator, ProcessNoise, Sensors, default_sensors, design_schedule,
                         simulate_closed_loop_estimated)

#: process noise of the filter: the illustrative gust densities of docs/estimation.md's tables
#: (200 N/sqrt(Hz) on the car, 150 N/sqrt(Hz) on the trailer, force walk 20 N/sqrt(s))
NOISE = ProcessNoise(200.0, 150.0, 20.0)
#: extra states of both filters: the gyro and accelerometer biases (observable from the vehicle's
#: own sensors, docs/estimation.md)
EXTRA_STATES = ("gyro_bias", "acc_bias")
#: design speeds of the filter around the study's speed (the runs keep the speed constant)
FILTER_SPEEDS = (0.9, 1.0, 1.1)
SEEDS = tuple(range(1, 11))   #: sensor realizations of every run on measurements
T_STEP = 5.0                  #: length of the Fig. 11 step [s]
T_KICK = 5.0                  #: length of the kick [s]
KICK_FIT_FROM = 0.5           #: F14: the damping fit starts here, after the vehicle mode has settled [s]
#: F14: the estimated loop's yaw-rate tracking error (RMS(r - r_d) / RMS(r_d)) may exceed the
#: true-state loop's by at most this: an engineering tolerance fixed before the run (five percent of
#: the reference's RMS yaw rate), not derived from a source
TRACK_EXCESS = 0.05
#: F14: the trailer damping ratio may differ from the true-state loop's by at most this: half of what
#: F10 calls a slight change (DZETA_SLIGHT), so that the estimate alone cannot decide F10
ZETA_DIFF = DZETA_SLIGHT / 2
#: F15: the relative increase of the cost (8) against the true-state loop, at most (an engineering
#: tolerance fixed before the run: a tenth of the optimal cost)
COST_LOSS = 0.10
NEES_LATE = 3.0               #: F15: NEES also from here on, after the step's transient [s]
#: F16: the margins the estimator-based loop must keep: the classical 6 dB and 30 deg
GAIN_MARGIN_DB = 6.0
PHASE_MARGIN_DEG = 30.0
#: the actuator of every run: ideal (no lag, no limit). With the default lagged, rate-limited
#: actuator the full-state loop limit-cycles in the 1 deg step even on the true state (its command
#: rate saturated nearly every tick; F15 reports how many), so that comparing the two loops would
#: compare two limit cycles rather than the estimate; F16's linear loops have no lag either. The
#: controller's own command clamps (5 deg, 30 deg/s) stay.
ACTUATOR = Actuator.ideal()


def _sensor_sets():
    return {"vehicle": default_sensors(), "hitch": default_sensors(hitch_angle=True)}


def _filter(p: Params, u: float, sensors) -> Estimator:
    return Estimator(design_schedule(p, np.array(FILTER_SPEEDS) * u, sensors, NOISE, EXTRA_STATES, Ts=TS))


def _step(T: float):
    t = np.arange(0.0, T + 0.5 * TS, TS)
    df = np.full_like(t, math.radians(STEP_DEG))
    df[0] = 0.0
    return t, df


def _rel_rms(e, ref) -> float:
    return float(np.sqrt(np.mean(np.square(e))) / max(np.sqrt(np.mean(np.square(ref))), 1e-12))


def _runs(p, u, gains, sensors, est, t, df, x0=None):
    """The true-state run and one run on measurements per seed."""
    true = simulate_closed_loop(p, u, gains.controller(p, Ts=TS), t, df, x0=x0, model="nonlinear", actuator=ACTUATOR)
    est_runs = [simulate_closed_loop_estimated(p, u, gains, Sensors(sensors, Ts=TS, seed=s), est, t, df, x0=x0,
                                               actuator=ACTUATOR) for s in SEEDS]
    return true, est_runs


def _saturated(r) -> float:
    """Share of the run's ticks whose command the controller clamped (Status.CommandSaturated)."""
    return float(np.mean(np.asarray(r.tick_status) == int(_core.Status.CommandSaturated)))


def _complete(runs, n: int) -> bool:
    return all(r.x.shape[0] == n for r in runs)


# ----------------------------------------------------------------------------- F14
def finding14(p: Params, u: float) -> Finding:
    gains = gain_schedule(p, schedule_speeds(), "vehicle", progress=False)
    sensors = _sensor_sets()["vehicle"]
    est = _filter(p, u, sensors)
    t, df = _step(T_STEP)
    true, runs = _runs(p, u, gains, sensors, est, t, df)
    rd = true.x_ref[:, 1]
    e_true = _rel_rms(true.x[:, 1] - rd, rd)
    e_est = [_rel_rms(r.x[:, 1] - rd[: r.x.shape[0]], rd) for r in runs]
    tk = np.arange(0.0, T_KICK + 0.5 * TS, TS)
    x0 = [0.0, 0.0, math.radians(targets.KICK_RATE_DEG_S), 0.0]
    ktrue, kruns = _runs(p, u, gains, sensors, est, tk, np.zeros_like(tk), x0=x0)
    f_true, z_true = pair_damping(tk, ktrue.x[:, 2], KICK_FIT_FROM)
    z_est = [pair_damping(tk[: r.x.shape[0]], r.x[:, 2], KICK_FIT_FROM)[1] for r in kruns]
    complete = _complete(runs, t.size) and _complete(kruns, tk.size)
    worst_e = max(e_est)
    worst_dz = max(abs(z - z_true) for z in z_est)
    measured = {"yaw_rate_error_true_state": e_true, "yaw_rate_error_estimated_mean": float(np.mean(e_est)),
                "yaw_rate_error_estimated_worst": worst_e, "zeta_trailer_true_state": z_true,
                "f_trailer_true_state_Hz": f_true, "saturated_share_true_state": _saturated(true),
                "saturated_share_estimated_mean": float(np.mean([_saturated(r) for r in runs])), "zeta_trailer_estimated_mean": float(np.mean(z_est)),
                "zeta_trailer_estimated_worst_diff": worst_dz, "runs_on_measurements": len(SEEDS),
                "rms_v_error_m_s": float(np.mean([np.sqrt(np.mean((r.x_hat[:, 0] - r.x[:, 0]) ** 2)) for r in runs])),
                "steady_sigma_v_m_s": float(est.schedule.designs[1].steady_std[0])}
    return Finding(
        id="F14",
        title="Vehicle-state feedback (10) on the estimate from the vehicle's own sensors does what it does on the true state",
        predicate=f"over {len(SEEDS)} sensor realizations: yaw-rate tracking error (1 deg step, 120 km/h) <= true-state "
                  f"loop's + {TRACK_EXCESS}, and |zeta_trailer (kick) - true-state loop's| <= {ZETA_DIFF:g}, every run "
                  "complete",
        measured=measured,
        holds=bool(complete and worst_e <= e_true + TRACK_EXCESS and worst_dz <= ZETA_DIFF),
        note="Sensors: yaw gyro, lateral accelerometer (1 kHz), front and rear steer, speed, default errors "
             "(docs/estimation.md); the filter estimates v, r, phi, theta and both biases. Tracking error: RMS(r - r_d) / "
             "RMS(r_d) over the 5 s step of Fig. 11. Trailer damping: a damped sinusoid fitted (least squares) to the hitch "
             f"rate from {KICK_FIT_FROM:g} s to {T_KICK:g} s after a kick of {targets.KICK_RATE_DEG_S:g} deg/s (no steer); "
             "the same fit on both loops.")


# ----------------------------------------------------------------------------- F15
def _nees(runs, P4: np.ndarray, n_rows: int) -> Tuple[float, float, float, float]:
    """Mean NEES over rows and seeds, the two-sided 95 % bounds of the seed average, and the share of
    rows whose seed average lies outside them (4 states, the posterior covariance ``P4``)."""
    Pi = np.linalg.inv(P4)
    e = np.stack([r.x_hat[:n_rows] - r.x[:n_rows] for r in runs])          # (seeds, rows, 4)
    nees = np.einsum("sri,ij,srj->sr", e, Pi, e)
    avg = nees.mean(axis=0)
    dof = 4 * len(runs)
    lo, hi = stats.chi2.ppf(0.025, dof) / len(runs), stats.chi2.ppf(0.975, dof) / len(runs)
    return float(nees.mean()), lo, hi, float(np.mean((avg < lo) | (avg > hi)))


def _replay_true_front_steer(schedule, r, df: np.ndarray) -> np.ndarray:
    """The estimates of the C++ filter replayed on a run's own measurements, speeds and rear-steer
    readings, but with the true front steer as its input instead of the front-steer sensor's."""
    meas = [SENSOR_NAMES.index(c) for c in schedule.measurements]
    valid = np.asarray(r.valid).astype(np.int64)
    mask = sum((((valid >> c) & 1) << i) for i, c in enumerate(meas))
    n = r.x.shape[0]
    d = np.column_stack([df[:n], r.y[:, SENSOR_NAMES.index("rear_steer")]])
    X, _, _ = Estimator(schedule).run(r.y[:, meas], mask.astype(float), d, r.y[:, SENSOR_NAMES.index("speed")])
    return X[:, :4]


class _Tail:
    """The rows of a run from ``k`` on (its ``x`` and ``x_hat``)."""

    def __init__(self, r, k: int) -> None:
        self.x, self.x_hat = r.x[k:], r.x_hat[k:]


def finding15(p: Params, u: float) -> Finding:
    gains = gain_schedule(p, schedule_speeds(), "full", progress=False)
    d120 = control_design(p, u, "full")
    sensors = _sensor_sets()["hitch"]
    est = _filter(p, u, sensors)
    fd = est.schedule.designs[1]
    t, df = _step(T_STEP)
    true, runs = _runs(p, u, gains, sensors, est, t, df)
    complete = _complete(runs, t.size)
    n = min(r.x.shape[0] for r in runs)
    scale = math.radians(STEP_DEG) ** 2
    J_true = step_cost_of_run(d120, true.x, true.x_ref, true.delta_r_applied, df, TS) / scale
    J_est = [step_cost_of_run(d120, r.x, true.x_ref[:n], r.delta_r_applied[:n], df[:n], TS) / scale for r in runs]
    loss = [j / J_true - 1.0 for j in J_est]
    err = np.stack([r.x_hat[:n] - r.x[:n] for r in runs])
    rms = np.sqrt(np.mean(err ** 2, axis=(0, 1)))
    sig = fd.steady_std[:4]
    to_unit = np.array([1.0, 180 / math.pi, 180 / math.pi, 180 / math.pi])
    names = ("v_m_s", "r_deg_s", "phi_deg_s", "theta_deg")
    measured: Dict[str, float] = {}
    for i, nm in enumerate(names):
        measured[f"rms_error_{nm}"] = float(rms[i] * to_unit[i])
        measured[f"steady_sigma_{nm}"] = float(sig[i] * to_unit[i])
    default_act = simulate_closed_loop(p, u, gains.controller(p, Ts=TS), t, df, model="nonlinear")
    measured.update({"saturated_share_true_state": _saturated(true),
                     "saturated_share_estimated_mean": float(np.mean([_saturated(r) for r in runs])),
                     "saturated_share_true_state_default_actuator": _saturated(default_act)})
    measured.update({"cost_true_state": J_true, "cost_estimated_mean": float(np.mean(J_est)),
                     "cost_loss_mean": float(np.mean(loss)), "cost_loss_worst": max(loss)})
    nees, lo, hi, outside = _nees(runs, fd.P_post[:4, :4], n)
    late = int(round(NEES_LATE / TS))
    nees_late = _nees([_Tail(r, late) for r in runs], fd.P_post[:4, :4], n - late)[0] if n > late else math.nan
    replay = [_Tail(r, 0) for r in runs]
    for q, r in zip(replay, runs):
        q.x_hat = _replay_true_front_steer(est.schedule, r, df)
    nees_replay = _nees(replay, fd.P_post[:4, :4], n)[0]
    measured.update({"nees_mean_nonlinear": nees, "nees_mean_replayed_with_true_front_steer": nees_replay, f"nees_mean_nonlinear_after_{NEES_LATE:g}s": nees_late,
                     "nees_expected": 4.0, "nees_avg_bound_low": lo, "nees_avg_bound_high": hi,
                     "nees_share_of_steps_outside": outside})
    return Finding(
        id="F15",
        title="Full-state feedback (12) on the estimate with a hitch-angle sensor: estimation error and the cost it adds",
        predicate=f"over {len(SEEDS)} sensor realizations of the 1 deg step at 120 km/h: cost (8) of each run on "
                  f"measurements <= (1 + {COST_LOSS:g}) x the true-state loop's, every run complete",
        measured=measured,
        holds=bool(complete and max(loss) <= COST_LOSS),
        note="Sensors: the vehicle's plus the hitch-angle sensor (100 Hz, 1 sample latency, 360/4096 deg quantum); the "
             "filter estimates v, r, phi, theta and both biases. RMS error of x_hat - x over the run and the seeds, against "
             "the filter's steady sigma after a correction (its own linear noise model); the hitch-angle sensor's latency is not "
             "compensated (docs/estimation.md). Saturated share: ticks whose command the controller clamped (its 30 deg/s "
             "rate limit), on the ideal actuator, and on the true state with the default actuator. Cost: int e~' W e~ + rho "
             "delta_r~^2 dt over the 5 s run per unit step (the design's weights, deviation coordinates). NEES: (x_hat - "
             "x)' P_post^-1 (x_hat - x) over the four states of the car and trailer on the nonlinear plant, reported, not "
             f"judged (4 if the filter's model held); bounds: the chi-square 95 % interval of the {len(SEEDS)}-seed average. "
             "Replayed: the same filter on the same measurements with the true front steer as its input: the front-steer "
             "sensor samples at 100 Hz, so the step reaches the filter up to 10 ms late, and the filter treats its input "
             "as current.")


# ----------------------------------------------------------------------------- F16
def _margin_entries(tag: str, m) -> Dict[str, float]:
    return {f"{tag}_gain_up_dB": m.gain_up_db, f"{tag}_gain_down_dB": m.gain_down_db, f"{tag}_phase_deg": m.phase_deg,
            f"{tag}_delay_ms": m.delay_s * 1e3, f"{tag}_stable": float(m.stable)}


def finding16(p: Params, u: float) -> Finding:
    A, B = linear_model(p, u)
    measured: Dict[str, float] = {}
    tyre = {}
    for scheme, sens in (("full", "hitch"), ("full", "vehicle"), ("vehicle", "vehicle")):
        Kx = control_design(p, u, scheme).Kx
        fd = _filter(p, u, _sensor_sets()[sens]).schedule.designs[1]
        key = f"{scheme}_fb_{sens}_sensors"
        if sens == "hitch" or scheme == "vehicle":
            measured.update(_margin_entries(f"{scheme}_fb_continuous", loop_margins(continuous_loop(A, B[:, 1], Kx))))
            measured.update(_margin_entries(f"{scheme}_fb_sampled", loop_margins(state_feedback_loop(fd, Kx))))
        measured.update(_margin_entries(f"{key}_lqg_measured_steer", loop_margins(lqg_loop(fd, Kx, "measured"))))
        tyre[key] = loop_margins(lqg_loop(fd, Kx, "tyre"))
        measured.update(_margin_entries(f"{key}_lqg_tyre", tyre[key]))
    m = tyre["full_fb_hitch_sensors"]
    return Finding(
        id="F16",
        title="Margins at the rear-steer input: state feedback against estimator + state feedback (LQG), 120 km/h",
        predicate=f"full-state feedback on the estimate with the hitch-angle sensor, the loop broken after the rear-steer "
                  f"position sensor (tyre side): stable, gain margin >= {GAIN_MARGIN_DB:g} dB up and down, phase margin >= "
                  f"{PHASE_MARGIN_DEG:g} deg",
        measured=measured,
        holds=bool(m.stable and m.gain_up_db >= GAIN_MARGIN_DB and m.gain_down_db >= GAIN_MARGIN_DB
                   and m.phase_deg >= PHASE_MARGIN_DEG),
        note="Discrete loops at the filter's 1 kHz on its own zero-order-hold model of (3), ideal actuator (M1 has the "
             "lag for state feedback); continuous: K_x (sI - A)^-1 b, the LQR's guarantee (inf / 6 dB / 60 deg) applying "
             "to full-state feedback. 'measured_steer': the loop broken before the position sensor, whose reading the "
             "estimator takes: it equals the state-feedback loop. 'tyre': broken after it (a cornering-stiffness error): "
             "the LQG loop of Doyle (1978), with no guaranteed margin. Margins by python-control stability_margins over "
             "all crossings of the frequency response (1e-3 rad/s to Nyquist); inf = no crossing on that side; delay "
             "margin = phase margin / crossover frequency.")


# ----------------------------------------------------------------------------- the whole part
#: The steps :func:`run` announces through its ``progress`` (a line each): F14, F15, F16.
STEPS = 3


def run(p: Params, out_dir=None, progress: Optional[Callable[[str], None]] = None) -> Tuple[List[Finding], List[str]]:
    """The estimation part of the study for the parameter set ``p``: findings F14-F16 (no figures)."""
    say = progress if progress is not None else (lambda s: None)
    u = kph(U_DESIGN_KPH)
    say("  estimation: F14, vehicle-state feedback on the estimate from the vehicle's sensors")
    f14 = finding14(p, u)
    say("  estimation: F15, full-state feedback on the estimate with a hitch-angle sensor")
    f15 = finding15(p, u)
    say("  estimation: F16, margins of state feedback and of the LQG loop")
    f16 = finding16(p, u)
    return [f14, f15, f16], []
