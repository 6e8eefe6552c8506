"""The steady-state Kalman filter on the linear model (3), designed over speed.

The filter's model, at each design speed ``u``, discretised by zero-order hold at the
controller's sample time ``Ts``::

    x[k+1] = Ad x[k] + Bd d[k] + w[k],        d = [delta_f, delta_r]   (known inputs)
    y[k]   = C x[k]  + D d[k]  + e[k]

with ``x`` the four states of (3) ``[v, r, phi, theta]`` followed by the optional extra states:

* ``gyro_bias`` [rad/s], ``acc_bias`` [m/s^2], ``trailer_gyro_bias`` [rad/s]: sensor biases as
  random walks (the channel's ``bias_walk``), added to their channel's measurement;
* ``car_force``, ``trailer_force`` [N]: constant lateral forces (road camber, a steady crosswind)
  on the car at its CG and on the trailer at its CG, as random walks (``noise.force_walk``).

Process noise ``w`` stands for unmodelled lateral forces -- wind gusts on the car and the trailer --
white forces of densities ``noise.car_force`` and ``noise.trailer_force`` [N/sqrt(Hz)] at the two
CGs, plus the walks above and the front-steer measurement's noise (it enters through ``Bd``; its
correlation with the accelerometer's feed-through is neglected). ``Qd`` is the exact discretisation
of the continuous noise (Van Loan). ``R`` is diagonal: each channel's sample variance plus its
quantization's ``quantum^2 / 12``.

The steady-state prior covariance ``P`` solves the filter's discrete Riccati equation (the core's
DARE on the dual pair ``(Ad', C')``). Predict-and-correct uses ``K = P C' (C P C' + R)^-1``:
``x_post = x_prior + K (y - C x_prior - D d)``; python-control's ``dlqe`` returns the predictor gain
``L = Ad K``. A gain is kept for every non-empty subset of the measurements (bitmask over the
measured channels in their order), for the sensors that deliver at their own rates.

Observability is checked per speed and mode before the Riccati solve: a scaled PBH test
(states by their typical magnitudes, measurements by theirs): for each eigenvalue ``lambda`` of the
continuous augmented ``A``, ``sigma_min([(lambda I - A_s) / |A_s|; C_s])`` must be at least
``MIN_OBSERVABILITY``; a mode below it is refused with a ValueError naming the mode, its states and
the sensor set. What the sensor sets cannot observe is described in ``docs/estimation.md``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg

from .. import _core
from .._errors import ParameterError
from .._model import linear_model
from .._params import Params, _real
from ..control.schedule import _speeds
from .sensors import SENSOR_NAMES, SensorSet

__all__ = ["ProcessNoise", "EstimatorDesign", "EstimatorSchedule", "design", "design_schedule", "MEASURED_CHANNELS",
           "EXTRA_STATES", "MIN_OBSERVABILITY", "observability"]

#: channels that can be measurements of the state (the others are inputs or the schedule's speed)
MEASURED_CHANNELS: Tuple[str, ...] = ("yaw_rate", "lateral_acc", "hitch_angle", "trailer_yaw_rate")
#: the optional extra states, in the order they follow [v, r, phi, theta]
EXTRA_STATES: Tuple[str, ...] = ("gyro_bias", "acc_bias", "trailer_gyro_bias", "car_force", "trailer_force")
_BIAS_OF = {"gyro_bias": "yaw_rate", "acc_bias": "lateral_acc", "trailer_gyro_bias": "trailer_yaw_rate"}
#: the scaled PBH measure below which a mode counts as unobservable or badly observable
MIN_OBSERVABILITY = 1e-4
# typical magnitudes of the PBH scaling: states, then measurements (an ordinary manoeuvre at speed:
# 0.5 m/s of sideslip velocity, 0.1 rad/s of yaw rate and hitch rate, 3 deg of hitch angle, 0.5 deg/s
# of gyro bias, 0.5 m/s^2 of accelerometer bias, 500 N of lateral force on either body)
_TYPICAL_STATE = {"v": 0.5, "r": 0.1, "phi": 0.1, "theta": 0.05, "gyro_bias": 0.01, "acc_bias": 0.5,
                  "trailer_gyro_bias": 0.01, "car_force": 500.0, "trailer_force": 500.0}
_TYPICAL_MEAS = {"yaw_rate": 0.1, "lateral_acc": 1.0, "hitch_angle": 0.05, "trailer_yaw_rate": 0.1}


@dataclass(frozen=True)
class ProcessNoise:
    """Unmodelled lateral forces, as white noise of density [N/sqrt(Hz)] at each body's CG
    (wind gusts), and the random-walk density [N/sqrt(s)] of the constant forces (camber, steady
    crosswind) of the ``car_force`` / ``trailer_force`` states."""

    car_force: float
    trailer_force: float
    force_walk: float = 0.0


@dataclass(frozen=True, eq=False)
class EstimatorDesign:
    """The filter at one speed ``u`` [m/s]. ``measurements`` are the channels of ``C``'s rows,
    ``states`` the names of the state vector.

    ``K`` (n, m) is the correct gain of the full set, ``L = Ad K`` the predictor gain (``dlqe``'s),
    ``P`` the steady prior covariance, ``P_post = (I - K C) P`` the posterior one; ``subsets`` maps
    a bitmask of the valid measurements to ``(K_s, S_s_inv)``: the steady correct gain for that
    subset, its columns of absent measurements zero, and the inverse innovation covariance of the
    subset padded with zeros (for the chi-square gate). ``observability`` is the scaled PBH measure
    per mode (eigenvalue of the continuous ``A``).
    """

    u: float
    Ts: float
    measurements: Tuple[str, ...]
    states: Tuple[str, ...]
    A: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Qd: np.ndarray
    R: np.ndarray
    P: np.ndarray
    K: np.ndarray
    L: np.ndarray
    P_post: np.ndarray
    subsets: Dict[int, Tuple[np.ndarray, np.ndarray]] = field(repr=False)
    observability: Tuple[Tuple[complex, float], ...] = field(repr=False)

    @property
    def steady_std(self) -> np.ndarray:
        """The steady estimation error's standard deviation per state, after a correction."""
        return np.sqrt(np.clip(np.diag(self.P_post), 0.0, None))


@dataclass(frozen=True, eq=False)
class EstimatorSchedule:
    """Filter designs over a grid of speeds (as :class:`hitchdyn.GainSchedule` holds gains)."""

    speeds: np.ndarray
    Ts: float
    measurements: Tuple[str, ...]
    states: Tuple[str, ...]
    designs: Tuple[EstimatorDesign, ...] = field(repr=False)

    def at(self, i: int) -> EstimatorDesign:
        return self.designs[i]

    def to_c_header(self, path, name: str = "hd_estimator_schedule", params: Optional[Params] = None) -> None:
        """Write a C header with the schedule as ``hd_estimator_point`` records for ``hd_estimator_init``.

        The header defines ``static const hd_estimator_point <name>[<NAME>_N]`` (matrices row-major,
        padded with zeros to the C interface's sizes), ``<NAME>_N``, ``<NAME>_STATES`` (n),
        ``<NAME>_MEASUREMENTS`` (m), ``<NAME>_TS`` [s], ``<name>_channels[m]`` (each measurement's
        channel in ``SENSOR_NAMES``, the order of ``hitchdyn::SensorChannel``) and ``<name>_gate[4]``
        (:data:`~hitchdyn.estimation.ESTIMATOR_GATE`), for ``hd_estimator_init(&e, <name>, <NAME>_N,
        <NAME>_STATES, <NAME>_MEASUREMENTS, <name>_gate, &check)``. With ``params`` it also defines
        ``static const hd_params <name>_params``, the vehicle the filter was designed for. The numbers
        are the ones :class:`~hitchdyn.estimation.Estimator` passes to the core, with 17 significant
        digits, so they read back bit for bit and a C filter built from the header gives the same
        estimates."""
        from .estimator import ESTIMATOR_GATE, _pack

        if not (isinstance(name, str) and name.isidentifier() and name.isascii()):
            raise ParameterError(f"name = {name!r} is invalid: must be a C identifier", field="name", value=name,
                                 bound="a C identifier")
        if self.speeds.size > _core.MAX_ESTIMATOR_SCHEDULE:
            raise ParameterError(f"the schedule has {self.speeds.size} speeds; hd_estimator holds at most "
                                 f"{_core.MAX_ESTIMATOR_SCHEDULE}", field="speeds", value=self.speeds.size,
                                 bound=f"<= {_core.MAX_ESTIMATOR_SCHEDULE} speeds")
        if params is not None and not isinstance(params, Params):
            raise TypeError(f"params must be a hitchdyn.Params, got {type(params).__name__}")
        speeds, n, m, Ad, Bd, C, D, K, Si, S_diag = _pack(self)
        N, M = _core.MAX_ESTIMATOR_STATES, _core.MAX_ESTIMATOR_MEASUREMENTS
        big = name.upper()
        rows = [_c_point(speeds[i], Ad[i], Bd[i], C[i], D[i], K[i], Si[i], S_diag[i], N, M) for i in range(speeds.size)]
        chan = ", ".join(str(SENSOR_NAMES.index(c)) for c in self.measurements)
        lines = [
            f"/* A hitchdyn estimator schedule (steady-state Kalman filter), {speeds.size} speeds from "
            f"{speeds[0] * 3.6:.4g} to {speeds[-1] * 3.6:.4g} km/h, Ts = {self.Ts:g} s.",
            f" * States (n = {n}): {', '.join(self.states)}.",
            f" * Measurements (m = {m}), the order of y: {', '.join(self.measurements)}.",
            " * Fields of hd_estimator_point: u [m/s], Ad, Bd, C, D, K[subset], Sinv[subset], S_diag (row-major,",
            f" * zero-padded to {N} states and {M} measurements). */",
            f"#ifndef {big}_H", f"#define {big}_H", "", "#include <hitchdyn/hitchdyn_c.h>", "",
            f"#define {big}_N {speeds.size}", f"#define {big}_STATES {n}", f"#define {big}_MEASUREMENTS {m}",
            f"#define {big}_TS {_G % self.Ts}", "",
            "/* the sensor channel of each measurement (hitchdyn::SensorChannel, hitchdyn.estimation.SENSOR_NAMES) */",
            f"static const int {name}_channels[{big}_MEASUREMENTS] = {{{chan}}};", "",
            "/* chi-square gate on e' S^-1 e for 1..4 measurements (quantiles at 1 - 1e-4) */",
            f"static const double {name}_gate[HD_MAX_ESTIMATOR_MEASUREMENTS] = {_c_list(ESTIMATOR_GATE)};", ""]
        if params is not None:
            vals = [getattr(params, k) for k in ("m1", "Iz1", "a1", "b1", "c", "m2", "Iz2", "a2", "b2", "Cf", "Cr", "Ct")]
            lines += ["/* the vehicle of the design: m1, Iz1, a1, b1, c, m2, Iz2, a2, b2, Cf, Cr, Ct (SI) */",
                      f"static const hd_params {name}_params = {_c_list(vals)};", ""]
        lines += [f"static const hd_estimator_point {name}[{big}_N] = {{", *rows, "};", "", f"#endif /* {big}_H */", ""]
        Path(path).write_text("\n".join(lines), encoding="ascii")


_G = "%.17g"


def _c_list(a) -> str:
    """A C initializer of the nested sequence ``a``, 17 significant digits."""
    if np.ndim(a) == 0:
        return _G % float(a)
    return "{" + ", ".join(_c_list(v) for v in a) + "}"


def _pad(a: np.ndarray, shape) -> np.ndarray:
    out = np.zeros(shape)
    out[tuple(slice(0, k) for k in a.shape)] = a
    return out


def _c_point(u, Ad, Bd, C, D, K, Si, S_diag, N: int, M: int) -> str:
    """One hd_estimator_point initializer, padded to N states and M measurements."""
    S = 1 << M
    parts = [_G % float(u), _c_list(_pad(Ad, (N, N))), _c_list(_pad(Bd, (N, 2))), _c_list(_pad(C, (M, N))),
             _c_list(_pad(D, (M, 2))), _c_list(_pad(K, (S, N, M))), _c_list(_pad(Si, (S, M, M))),
             _c_list(_pad(S_diag, (M,)))]
    return "  {" + ",\n   ".join(parts) + "},"


def _extra_states(states, sensors: SensorSet, meas: Tuple[str, ...]) -> Tuple[str, ...]:
    if isinstance(states, str):
        states = (states,)
    out = []
    for s in states:
        if s not in EXTRA_STATES:
            raise ParameterError(f"states: {s!r} is invalid: must be among {', '.join(EXTRA_STATES)}", field="states",
                                 value=s, bound=", ".join(EXTRA_STATES))
        if s in out:
            raise ParameterError(f"states: {s!r} is given twice", field="states", value=s, bound="each once")
        if s in _BIAS_OF and _BIAS_OF[s] not in meas:
            raise ParameterError(f"states: {s!r} needs the {_BIAS_OF[s]} sensor, which is not enabled", field="states",
                                 value=s, bound="the bias of an enabled sensor")
        if s in _BIAS_OF and not sensors.specs[_BIAS_OF[s]].bias_walk > 0:
            raise ParameterError(f"states: {s!r} needs the {_BIAS_OF[s]} sensor's bias_walk > 0 (a bias state without "
                                 "noise has no stabilising filter)", field="states", value=s, bound="bias_walk > 0")
        out.append(s)
    return tuple(sorted(out, key=EXTRA_STATES.index))


def _force_columns(p: Params, B: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """d x_dot / d F of a lateral force [N] at the car's CG and at the trailer's CG, from the input
    matrix of (3): a force at the car's CG is the front and rear axle forces in the ratio that leaves
    no moment about the CG (b1 : a1 over the wheelbase); a force at the trailer's CG is a force at the
    trailer axle (a2 / l2 of it) and one at the hitch (b2 / l2), the hitch force being the front and
    rear axle forces with no moment about the hitch. An axle force F is the steer input F / C_axle."""
    wb = p.a1 + p.b1
    l2 = p.a2 + p.b2
    front, rear, trailer = B[:, 0] / p.Cf, B[:, 1] / p.Cr, B[:, 2] / p.Ct
    car = (p.b1 / wb) * front + (p.a1 / wb) * rear
    hitch = ((p.b1 - p.c) / wb) * front + ((p.a1 + p.c) / wb) * rear
    return car, (p.a2 / l2) * trailer + (p.b2 / l2) * hitch


def _model(p: Params, u: float, sensors: SensorSet, meas: Tuple[str, ...], extra: Tuple[str, ...], noise: ProcessNoise):
    """Continuous (A, Bu, G, Qc) of the augmented state and the measurement (C, D, R)."""
    A4, B4 = linear_model(p, u)
    g_car, g_tr = _force_columns(p, B4)
    n = 4 + len(extra)
    idx = {s: 4 + i for i, s in enumerate(extra)}
    A = np.zeros((n, n))
    A[:4, :4] = A4
    if "car_force" in idx:
        A[:4, idx["car_force"]] = g_car
    if "trailer_force" in idx:
        A[:4, idx["trailer_force"]] = g_tr
    Bu = np.zeros((n, 2))
    Bu[:4] = B4[:, :2]
    # continuous noise inputs: gust forces, then one per walk state
    cols, dens = [np.r_[g_car, np.zeros(n - 4)], np.r_[g_tr, np.zeros(n - 4)]], [noise.car_force, noise.trailer_force]
    for s in extra:
        e = np.zeros(n)
        e[idx[s]] = 1.0
        cols.append(e)
        dens.append(sensors.specs[_BIAS_OF[s]].bias_walk if s in _BIAS_OF else noise.force_walk)
    G = np.array(cols).T
    Qc = np.diag(np.square(dens))
    m = len(meas)
    C = np.zeros((m, n))
    D = np.zeros((m, 2))
    R = np.zeros((m, m))
    for i, ch in enumerate(meas):
        sp = sensors.specs[ch]
        if ch == "yaw_rate":
            C[i, 1] = 1.0
        elif ch == "lateral_acc":
            # a_y = v_dot + u r + acc_x r_dot (the r^2 term is second order)
            C[i] = A[0] + sensors.acc_x * A[1]
            C[i, 1] += u
            D[i] = Bu[0] + sensors.acc_x * Bu[1]
        elif ch == "hitch_angle":
            C[i, 3] = 1.0
        elif ch == "trailer_yaw_rate":
            C[i, 1] = C[i, 2] = 1.0
        R[i, i] = sp.sigma**2 + sp.quantum**2 / 12.0
        if not R[i, i] > 0:
            raise ParameterError(f"sensor {ch}: its noise_density and quantum are both 0, so the filter would trust it "
                                 "exactly (R = 0)", field=ch, value=0.0, bound="noise_density > 0 or quantum > 0")
    for s in extra:
        if s in _BIAS_OF:
            C[meas.index(_BIAS_OF[s]), idx[s]] = 1.0
    return A, Bu, G, Qc, C, D, R


def _van_loan(A: np.ndarray, GQG: np.ndarray, Ts: float) -> Tuple[np.ndarray, np.ndarray]:
    """(Ad, Qd) of x_dot = A x + w, E[w w'] = GQG delta(t), over Ts (Van Loan, 1978)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = GQG
    M[n:, n:] = A.T
    F = scipy.linalg.expm(M * Ts)
    Ad = F[n:, n:].T
    Qd = Ad @ F[:n, n:]
    return Ad, (Qd + Qd.T) / 2


def _mode_words(lam: complex, vec: np.ndarray, states: Tuple[str, ...]) -> str:
    w = np.abs(vec) / max(np.max(np.abs(vec)), 1e-300)
    main = [states[i] for i in np.argsort(-w) if w[i] > 0.3]
    if abs(lam.imag) > 1e-9:
        kind = f"oscillatory mode at {abs(lam.imag) / (2 * math.pi):.3g} Hz, damping {-lam.real / abs(lam):.3g}"
    else:
        kind = f"real mode at lambda = {lam.real:.4g} 1/s"
    return f"{kind} (mostly {', '.join(main)})"


def observability(A: np.ndarray, C: np.ndarray, states: Tuple[str, ...], meas: Tuple[str, ...]):
    """The scaled PBH measure per eigenvalue of the continuous ``A``: ``[(lambda, measure, words)]``."""
    Ts_ = np.array([_TYPICAL_STATE[s] for s in states])
    Ty = np.array([_TYPICAL_MEAS[m] for m in meas])
    As = A * Ts_[None, :] / Ts_[:, None]
    Cs = C * Ts_[None, :] / Ty[:, None]
    rho = max(np.linalg.norm(As, 2), 1e-300)
    out = []
    for lam in np.linalg.eigvals(As):
        Mx = np.vstack([(lam * np.eye(len(states)) - As) / rho, Cs])
        _, s, Vh = np.linalg.svd(Mx)
        out.append((complex(lam), float(s[-1]), _mode_words(complex(lam), Vh[-1].conj(), states)))
    return out


def _kalman(Ad, Qd, C, R, what: str):
    """Steady prior covariance P and correct gain K of the pair (Ad, C) by the core's DARE."""
    P, _, _ = _core.dare(Ad.T, C.T, Qd, R, what=what)
    P = (P + P.T) / 2
    S = C @ P @ C.T + R
    K = np.linalg.solve(S, C @ P).T
    return P, K, S


def design(p: Params, u: float, sensors: SensorSet, noise: ProcessNoise, states: Sequence[str] = (),
           Ts: float = 1e-3) -> EstimatorDesign:
    """The steady-state filter at one speed ``u`` [m/s] (see the module's description).

    ``sensors``: the enabled channels among ``MEASURED_CHANNELS`` are the measurements; ``states``:
    the extra states (``EXTRA_STATES``). Raises a ValueError naming the mode and the sensor set when
    a mode is unobservable or badly observable."""
    if not isinstance(sensors, SensorSet):
        raise TypeError(f"sensors must be a SensorSet, got {type(sensors).__name__}")
    if not isinstance(noise, ProcessNoise):
        raise TypeError(f"noise must be a ProcessNoise, got {type(noise).__name__}")
    for name in ("car_force", "trailer_force", "force_walk"):
        v = _real(getattr(noise, name), f"noise.{name}", "N/sqrt(Hz)")
        if not (math.isfinite(v) and v >= 0):
            raise ParameterError(f"noise.{name} = {v:g} is invalid: must be finite and >= 0", field=f"noise.{name}",
                                 value=v, bound="finite and >= 0")
    Ts = _real(Ts, "Ts", "s")
    if not (math.isfinite(Ts) and Ts > 0):
        raise ParameterError(f"Ts = {Ts:g} s is invalid: must be finite and > 0 s", field="Ts", value=Ts, bound="> 0 s")
    meas = tuple(c for c in MEASURED_CHANNELS if sensors.specs[c].enabled)
    if not meas:
        raise ParameterError(f"sensors: no measurement of the state is enabled (one of {', '.join(MEASURED_CHANNELS)})",
                             field="sensors", value=None, bound="at least one of " + ", ".join(MEASURED_CHANNELS))
    extra = _extra_states(states, sensors, meas)
    names = ("v", "r", "phi", "theta") + extra
    if any(s in extra for s in ("car_force", "trailer_force")) and not noise.force_walk > 0:
        raise ParameterError("noise.force_walk must be > 0 with a force state (a constant without noise has no "
                             "stabilising filter)", field="noise.force_walk", value=noise.force_walk, bound="> 0")
    A, Bu, G, Qc, C, D, R = _model(p, float(u), sensors, meas, extra, noise)
    obs = observability(A, C, names, meas)
    for lam, mu, words in obs:
        if not mu >= MIN_OBSERVABILITY:
            raise ParameterError(
                f"at u = {u:g} m/s the {words} is {'unobservable' if mu < 1e-9 else 'badly observable'} from the "
                f"sensor set {{{', '.join(meas)}}}: scaled PBH measure {mu:.3g} < {MIN_OBSERVABILITY:g}; leave a state "
                f"out{' or add a sensor (e.g. hitch_angle)' if 'hitch_angle' not in meas else ' or add a sensor'}", field="sensors", value=", ".join(meas),
                bound=f"scaled PBH measure >= {MIN_OBSERVABILITY:g} for every mode")
    Ad, Qd = _van_loan(A, G @ Qc @ G.T, Ts)
    _, Bd = _core.c2d(A, Bu, Ts)
    # the front steer's measurement noise, held over a sample, enters like the input it is
    sf = sensors.specs["front_steer"]
    if sf.enabled:
        var_f = sf.sigma**2 + sf.quantum**2 / 12.0
        Qd = Qd + var_f * np.outer(Bd[:, 0], Bd[:, 0])
    P, K, _ = _kalman(Ad, Qd, C, R, f"estimator design at u = {u:g} m/s")
    m = len(meas)
    subsets: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
    for mask in range(1, 1 << m):
        rows = [i for i in range(m) if mask >> i & 1]
        Cs, Rs = C[rows], R[np.ix_(rows, rows)]
        try:
            Ps, Ks, Ss = _kalman(Ad, Qd, Cs, Rs, "subset")
        except ValueError:
            # the subset alone cannot stabilise the filter: the one-step gain from the full set's prior
            Ss = Cs @ P @ Cs.T + Rs
            Ks = np.linalg.solve(Ss, Cs @ P).T
        Kp = np.zeros((len(names), m))
        Kp[:, rows] = Ks
        Si = np.zeros((m, m))
        Si[np.ix_(rows, rows)] = np.linalg.inv(Ss)
        subsets[mask] = (Kp, Si)
    n = len(names)
    P_post = (np.eye(n) - K @ C) @ P
    return EstimatorDesign(u=float(u), Ts=Ts, measurements=meas, states=names, A=A, Ad=Ad, Bd=Bd, C=C, D=D, Qd=Qd, R=R,
                           P=P, K=K, L=Ad @ K, P_post=(P_post + P_post.T) / 2, subsets=subsets,
                           observability=tuple((lam, mu) for lam, mu, _ in obs))


def design_schedule(p: Params, speeds, sensors: SensorSet, noise: ProcessNoise, states: Sequence[str] = (),
                    Ts: float = 1e-3) -> EstimatorSchedule:
    """:func:`design` at every speed of ``speeds`` [m/s] (increasing; at most ``MAX_SCHEDULE``)."""
    sp = _speeds(speeds)
    ds = tuple(design(p, float(u), sensors, noise, states, Ts) for u in sp)
    return EstimatorSchedule(speeds=sp, Ts=ds[0].Ts, measurements=ds[0].measurements, states=ds[0].states, designs=ds)
