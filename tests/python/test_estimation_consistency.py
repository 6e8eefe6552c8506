"""Consistency of the designed Kalman filter: on the filter's own linear plant, driven by exactly its
own noise model (process noise per ``Qd``, measurement noise per ``R``, at its rate ``Ts``), the
steady gain must give normalized estimation errors (NEES) and innovations (NIS) of the chi-square
size its covariances promise.

Set-up, vectorised over ``N_RUNS`` independent realizations: the state starts from the steady prior
``x0 ~ N(0, P)`` with the estimate at zero, so the error has the steady covariance from the first
step on (no transient to skip). Each step: innovation ``nu = y - C x_prior`` with ``S = C P C' + R``,
``NIS = nu' S^-1 nu``; correct ``x_post = x_prior + K nu``, ``NEES = e' P_post^-1 e``; predict.

Under the model, at each step the sum over the runs of NEES is chi-square with ``n N_RUNS`` degrees of
freedom (NIS: ``m N_RUNS``), so the run average lies outside the two-sided 95 % bounds with
probability exactly 0.05. The innovations of the optimal steady filter are white, so NIS at different
steps are independent; the estimation error is not, so NEES is checked at steps ``3 tau`` apart
(``tau`` the slowest time constant of the error dynamics ``(I - K C) Ad``, in steps: a correlation of
``e^-3`` at most). The share of checked steps outside the bounds is then about binomial(T, 0.05); it
may reach the count that binomial exceeds with probability 1e-3, and no more.
"""

import math

import numpy as np
import pytest
from scipy import stats

import hitchdyn as h
from hitchdyn.estimation import ProcessNoise, default_sensors, design

P0 = h.nominal()
U = 120 / 3.6
NOISE = ProcessNoise(200.0, 150.0, 20.0)
N_RUNS = 100
P_OUT = 0.05         # two-sided 95 % bounds
P_TAIL = 1e-3        # the binomial tail the share of steps outside may reach
NEES_CHECKS = 60     # decorrelated steps at which NEES is checked
NIS_STEPS = 20000    # consecutive steps at which NIS is checked


def _sqrt_psd(M):
    w, V = np.linalg.eigh((M + M.T) / 2)
    return V * np.sqrt(np.clip(w, 0.0, None))


def _bounds(dof_per_run):
    dof = dof_per_run * N_RUNS
    return stats.chi2.ppf(P_OUT / 2, dof) / N_RUNS, stats.chi2.ppf(1 - P_OUT / 2, dof) / N_RUNS


def _allowed_share(T):
    return stats.binom.ppf(1 - P_TAIL, T, P_OUT) / T


def _correlation_steps(d):
    F = (np.eye(len(d.states)) - d.K @ d.C) @ d.Ad
    rho = float(np.max(np.abs(np.linalg.eigvals(F))))
    return -1.0 / math.log(rho)


def simulate(d, steps, every=1, seed=0, q_scale=1.0, nis_steps=NIS_STEPS):
    """Run averages of NEES (at every ``every``-th step) and NIS (at each of the first ``nis_steps``
    steps) over ``N_RUNS`` runs of the filter ``d`` on its own linear plant (its process noise
    scaled by ``q_scale``)."""
    rng = np.random.default_rng(seed)
    n, m = len(d.states), len(d.measurements)
    Lq, Lr, Lp = _sqrt_psd(q_scale * d.Qd), _sqrt_psd(d.R), _sqrt_psd(d.P)
    # whitening: NIS = |nu Ws|^2 with Ws Ws' = S^-1, NEES = |e We|^2 with We We' = P_post^-1
    Ws = np.linalg.cholesky(np.linalg.inv(d.C @ d.P @ d.C.T + d.R))
    We = np.linalg.cholesky(np.linalg.inv(d.P_post))
    AdT, CT, KT = d.Ad.T, d.C.T, d.K.T
    x = rng.standard_normal((N_RUNS, n)) @ Lp.T
    xh = np.zeros((N_RUNS, n))
    nees, nis = [], []
    block = 1000
    for k0 in range(0, steps, block):
        b = min(block, steps - k0)
        W = rng.standard_normal((b, N_RUNS, n)) @ Lq.T
        E = rng.standard_normal((b, N_RUNS, m)) @ Lr.T
        for j in range(b):
            k = k0 + j
            nu = (x - xh) @ CT + E[j]
            if k < nis_steps:
                nis.append(float(np.sum(np.square(nu @ Ws))) / N_RUNS)
            xh = xh + nu @ KT
            if k % every == 0:
                nees.append(float(np.sum(np.square((x - xh) @ We))) / N_RUNS)
            x = x @ AdT + W[j]
            xh = xh @ AdT
    return np.array(nees), np.array(nis)


def _share_outside(avg, dof):
    lo, hi = _bounds(dof)
    return float(np.mean((avg < lo) | (avg > hi)))


CASES = {
    "gyro, accelerometer": (default_sensors(), ()),
    "gyro, accelerometer, hitch angle": (default_sensors(hitch_angle=True), ()),
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    sensors, states = CASES[request.param]
    d = design(P0, U, sensors, NOISE, states, Ts=1e-3)
    every = int(math.ceil(3 * _correlation_steps(d)))
    nees, nis = simulate(d, NEES_CHECKS * every, every=every, seed=1)
    return d, nees, nis


def test_nees_of_the_steady_filter_within_chi_square_bounds(case):
    d, nees, _ = case
    assert nees.size == NEES_CHECKS
    share = _share_outside(nees, len(d.states))
    assert share <= _allowed_share(nees.size), (share, _allowed_share(nees.size))


def test_nis_of_the_steady_filter_within_chi_square_bounds(case):
    d, _, nis = case
    share = _share_outside(nis, len(d.measurements))
    assert share <= _allowed_share(nis.size), (share, _allowed_share(nis.size))
    # the overall mean is the chi-square mean m within its own 5-sigma band (independent steps)
    m = len(d.measurements)
    assert abs(np.mean(nis) - m) <= 5 * math.sqrt(2 * m / (N_RUNS * nis.size))


def test_nis_with_bias_states():
    """The filter of the closed loop (hitch angle, gyro and accelerometer biases): its bias modes
    decorrelate over tens of seconds, too slow for the NEES check here; its innovations are white
    whatever the state's correlation, so NIS is checked at every step."""
    d = design(P0, U, default_sensors(hitch_angle=True), NOISE, ("gyro_bias", "acc_bias"), Ts=1e-3)
    _, nis = simulate(d, NIS_STEPS, every=NIS_STEPS, seed=2)
    assert nis.size == NIS_STEPS
    share = _share_outside(nis, len(d.measurements))
    assert share <= _allowed_share(nis.size), (share, _allowed_share(nis.size))


def test_the_check_detects_a_plant_noisier_than_the_filter_assumes():
    """The same check on a plant whose process noise is four times the filter's Qd (twice the gust
    forces) fails: the bounds can be missed."""
    d = design(P0, U, default_sensors(hitch_angle=True), NOISE, (), Ts=1e-3)
    every = int(math.ceil(3 * _correlation_steps(d)))
    nees, nis = simulate(d, 20 * every, every=every, seed=3, q_scale=4.0)
    assert _share_outside(nees, len(d.states)) > _allowed_share(nees.size)
    assert _share_outside(nis, len(d.measurements)) > _allowed_share(nis.size)
