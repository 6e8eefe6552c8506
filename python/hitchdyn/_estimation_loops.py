"""The linear machinery of the estimation study (F14-F16): the loop of estimator and state feedback
broken at the rear-steer input, its margins, the damping of a measured response and the quadratic
cost of a run.

The estimator + state-feedback loop (the LQG loop), discrete at the filter's ``Ts``
-------------------------------------------------------------------------------------
Plant: the filter's own discretisation of (3), ``x[k+1] = Ad x[k] + b w[k]`` with ``w`` the rear
steer acting on the tyres over ``[k, k+1)``; the measurements at tick ``k`` are taken before the new
command acts, ``y[k] = C x[k] + d w[k-1]`` (``d`` the accelerometer's feed-through of the rear steer).
The estimator predicts with its input of the previous tick, corrects with the steady gain ``K`` and
the controller commands ``-K_x x_hat+[k]``. The estimator's rear-steer input is the position
sensor's reading, so where the loop is broken decides what it sees:

* ``"measured"``: a gain or phase error of the actuator, before the position sensor: the estimator
  is told the steer the tyres get. The estimation error is then driven by nothing the loop does and
  the loop transfer equals that of state feedback, ``K_x (zI - Ad)^-1 b``;
* ``"tyre"``: an error after the position sensor (the rear axle's cornering stiffness, a tyre's
  lag): the estimator is told the command, the plant gets something else. This is the loop of
  Doyle (1978), whose margins the state feedback's guarantee does not cover.

Each loop is an ``(A, B, C)`` triple with output ``K_x x_hat``, closed by ``w = -output``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

__all__ = ["Loop", "lqg_loop", "state_feedback_loop", "continuous_loop", "LoopMargins", "loop_margins",
           "pair_damping", "step_cost_of_run"]

#: frequency points of the margin computation (log spaced)
N_FREQ = 4000


@dataclass(frozen=True, eq=False)
class Loop:
    """A loop broken at the rear-steer input: ``x' = A x + B w`` (``x[k+1]`` if ``Ts > 0``), output
    ``C x``, closed by ``w = -C x``. ``Ts = 0``: continuous."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Ts: float

    def closed(self, gain: float = 1.0) -> np.ndarray:
        return self.A - gain * self.B @ self.C

    def stable(self, gain: float = 1.0) -> bool:
        ev = np.linalg.eigvals(self.closed(gain))
        return bool(np.max(np.abs(ev)) < 1.0) if self.Ts > 0 else bool(np.max(ev.real) < 0.0)

    def response(self, w: np.ndarray) -> np.ndarray:
        """The loop transfer at the angular frequencies ``w`` [rad/s]."""
        s = np.exp(1j * w * self.Ts) if self.Ts > 0 else 1j * w
        M = s[:, None, None] * np.eye(self.A.shape[0]) - self.A
        X = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (s.size,) + self.B.shape))
        return (self.C @ X)[:, 0, 0]


def _parts(design, Kx: np.ndarray):
    """Plant and estimator matrices of an :class:`~hitchdyn.estimation.EstimatorDesign`."""
    n = len(design.states)
    Kx_e = np.zeros(n)
    Kx_e[:4] = Kx
    return (design.Ad[:4, :4], design.Bd[:4, 1], design.C[:, :4], design.D[:, 1], design.Ad, design.Bd[:, 1], design.C,
            design.K, Kx_e)


def state_feedback_loop(design, Kx) -> Loop:
    """State feedback on the true state, sampled at the filter's ``Ts``: ``K_x (zI - Ad)^-1 b``."""
    Ad4, b, *_ = _parts(design, np.asarray(Kx, float))
    return Loop(A=Ad4, B=b.reshape(4, 1), C=np.asarray(Kx, float).reshape(1, 4), Ts=design.Ts)


def continuous_loop(A: np.ndarray, b: np.ndarray, Kx) -> Loop:
    """The continuous state-feedback loop ``K_x (sI - A)^-1 b``."""
    return Loop(A=np.asarray(A, float), B=np.asarray(b, float).reshape(-1, 1), C=np.asarray(Kx, float).reshape(1, -1),
                Ts=0.0)


def lqg_loop(design, Kx, where: str = "tyre") -> Loop:
    """The estimator + state-feedback loop broken at the rear-steer input (see the module doc).

    State ``[x (4), w[k-1], x_hat+[k-1] (n)]``; ``where`` is ``"tyre"`` or ``"measured"``."""
    Ad4, b, C4, d, Ade, be, Ce, K, Kx_e = _parts(design, np.asarray(Kx, float))
    n = Ade.shape[0]
    IKC = np.eye(n) - K @ Ce
    N = 4 + 1 + n
    A = np.zeros((N, N))
    A[:4, :4] = Ad4
    B = np.zeros((N, 1))
    B[:4, 0] = b
    B[4, 0] = 1.0
    # x_hat+[k] = M_x x[k] + M_w w[k-1] + M_q x_hat+[k-1]
    if where == "tyre":
        # the estimator is told its own command -K_x x_hat+[k-1], the plant gets w
        G = Ade - np.outer(be, Kx_e)
        M_x, M_w, M_q = K @ C4, K @ d, IKC @ G + np.outer(K @ d, Kx_e)
    elif where == "measured":
        M_x, M_w, M_q = K @ C4, IKC @ be, IKC @ Ade
    else:
        raise ValueError(f"where = {where!r} is invalid: must be 'tyre' or 'measured'")
    A[5:, :4], A[5:, 4], A[5:, 5:] = M_x, M_w, M_q
    C = np.zeros((1, N))
    C[0, :4], C[0, 4], C[0, 5:] = Kx_e @ M_x, Kx_e @ M_w, Kx_e @ M_q
    return Loop(A=A, B=B, C=C, Ts=design.Ts)


@dataclass(frozen=True)
class LoopMargins:
    """Margins of a :class:`Loop`: gain margins up and down [dB] (inf: no phase crossing on that
    side), phase margin [deg] (the smallest lag onto -1 over the gain crossings, in (0, 360]), delay
    margin [s] (the smallest lag / crossover frequency), and whether the nominal loop is stable."""

    gain_up_db: float
    gain_down_db: float
    phase_deg: float
    delay_s: float
    stable: bool


def loop_margins(loop: Loop, w_min: float = 1e-3, w_max: float = 1e4) -> LoopMargins:
    """:func:`control.stability_margins` (all crossings) on the loop's frequency response over
    ``[w_min, w_max]`` rad/s, below the Nyquist frequency for a discrete loop (``N_FREQ`` log-spaced
    points, phase unwrapped)."""
    import control

    top = min(w_max, 0.999 * math.pi / loop.Ts) if loop.Ts > 0 else w_max
    w = np.logspace(math.log10(w_min), math.log10(top), N_FREQ)
    H = loop.response(w)
    gm, pm, _, wpc, wgc, _ = control.stability_margins((np.abs(H), np.degrees(np.unwrap(np.angle(H))), w),
                                                       returnall=True)
    gm, pm, wpc, wgc = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (gm, pm, wpc, wgc))
    ok = np.isfinite(gm) & (gm > 0)
    up, down = gm[ok & (gm > 1.0)], gm[ok & (gm < 1.0)]
    g_up = 20 * math.log10(float(np.min(up))) if up.size else math.inf
    g_down = -20 * math.log10(float(np.max(down))) if down.size else math.inf
    okp = np.isfinite(pm) & (wgc > 0)
    if np.any(okp):
        lag = np.mod(pm[okp], 360.0)
        lag = np.where(lag == 0.0, 360.0, lag)
        ph, dl = float(np.min(lag)), float(np.min(np.radians(lag) / wgc[okp]))
    else:
        ph, dl = math.inf, math.inf
    return LoopMargins(gain_up_db=g_up, gain_down_db=g_down, phase_deg=ph, delay_s=dl, stable=loop.stable())


#: decay rates [1/s] the damping fit starts from (one fit from each, the best kept)
FIT_DECAYS = (0.1, 0.3, 1.0, 3.0, 10.0)


def pair_damping(t: np.ndarray, y: np.ndarray, t_from: float) -> Tuple[float, float]:
    """``(f [Hz], zeta)`` of the oscillation in ``y(t)`` for ``t >= t_from``: the damped sinusoid
    ``exp(-sigma t) (a cos(w_d t) + b sin(w_d t))`` fitted by nonlinear least squares, started at the
    frequency of the spectrum's peak and at each decay rate of ``FIT_DECAYS`` (amplitudes by linear
    least squares); the fit of least residual is kept. ``(nan, nan)`` when no fit converges."""
    from scipy.optimize import curve_fit

    m = t >= t_from - 1e-12
    tt, yy = np.asarray(t, float)[m] - t_from, np.asarray(y, float)[m]
    dt = float(t[1] - t[0])
    nfft = 1 << max(16, int(math.ceil(math.log2(yy.size))) + 2)
    spec = np.abs(np.fft.rfft(yy, nfft))
    wd0 = 2 * math.pi * (1 + int(np.argmax(spec[1:]))) / (nfft * dt)

    def model(x, a_, b_, sig_, wd_):
        return np.exp(-sig_ * x) * (a_ * np.cos(wd_ * x) + b_ * np.sin(wd_ * x))

    best, best_res = None, math.inf
    for sig0 in FIT_DECAYS:
        basis = np.column_stack([np.exp(-sig0 * tt) * np.cos(wd0 * tt), np.exp(-sig0 * tt) * np.sin(wd0 * tt)])
        c = np.linalg.lstsq(basis, yy, rcond=None)[0]
        try:
            par, _ = curve_fit(model, tt, yy, p0=[c[0], c[1], sig0, wd0])
        except RuntimeError:
            continue
        res = float(np.sum((model(tt, *par) - yy) ** 2))
        if np.all(np.isfinite(par)) and res < best_res:
            best, best_res = par, res
    if best is None:
        return math.nan, math.nan
    sig, wd = float(best[2]), abs(float(best[3]))
    return wd / (2 * math.pi), sig / math.hypot(sig, wd)


def step_cost_of_run(design, x: np.ndarray, x_ref: np.ndarray, delta_r: np.ndarray, delta_f: np.ndarray,
                     dt: float) -> float:
    """The cost (8) in deviation coordinates, ``int e~' W e~ + rho (delta_r - k_ss delta_f)^2 dt``,
    of a run (``x`` (n, 4), ``x_ref`` (n, 2), applied ``delta_r``, ``delta_f`` [rad]) under the
    control design ``design`` (a :class:`hitchdyn.control.Design`), with ``e~ = C_e (z - z_ss delta_f)``,
    ``z = [x, x_ref]``; trapezoidal rule over the run."""
    prob = design._problem
    z = np.column_stack([x, x_ref]) - np.outer(delta_f, prob.zss)
    e = z @ prob.Ce.T
    du = delta_r - prob.kss * delta_f
    g = np.einsum("ki,ij,kj->k", e, prob.W, e) + prob.rho * du ** 2
    return float(np.sum(0.5 * (g[1:] + g[:-1])) * dt)
