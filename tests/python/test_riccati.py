"""Riccati solvers / LQR of hitchdyn against python-control, SciPy and closed forms."""

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.signal import cont2discrete

import control

import hitchdyn as h

SIZES = [(1, 1), (2, 1), (3, 2), (4, 1), (4, 3), (6, 1), (6, 2), (8, 2), (10, 3), (12, 4)]


def _random_system(rng, n, m, discrete=False):
    A = rng.standard_normal((n, n))
    if discrete:
        A *= 1.3 / np.max(np.abs(np.linalg.eigvals(A)))  # some modes outside the unit circle
    B = rng.standard_normal((n, m))
    L = rng.standard_normal((n, n))
    Q = L @ L.T + 1e-3 * np.eye(n)
    Lr = rng.standard_normal((m, m))
    R = Lr @ Lr.T + 0.1 * np.eye(m)
    return A, B, Q, R


def _care_residual(A, B, Q, R, S):
    G = B @ np.linalg.solve(R, B.T)
    res = A.T @ S + S @ A - S @ G @ S + Q
    return np.linalg.norm(res) / (np.linalg.norm(Q) + 2 * np.linalg.norm(A.T @ S) + np.linalg.norm(S @ G @ S))


def _dare_residual(A, B, Q, R, S):
    W = R + B.T @ S @ B
    corr = A.T @ S @ B @ np.linalg.solve(W, B.T @ S @ A)
    res = A.T @ S @ A - S - corr + Q
    return np.linalg.norm(res) / (np.linalg.norm(Q) + np.linalg.norm(A.T @ S @ A) + np.linalg.norm(S) + np.linalg.norm(corr))


def _cond_scale(S):
    return max(1.0, np.linalg.cond(S))


def test_lqr_random_against_scipy_and_control():
    rng = np.random.default_rng(20030113)
    count = 0
    worst = 0.0
    for k in range(110):
        n, m = SIZES[k % len(SIZES)]
        A, B, Q, R = _random_system(rng, n, m)
        K, S, E = h.lqr(A, B, Q, R)
        S_ref = sla.solve_continuous_are(A, B, Q, R)
        K_ref = np.linalg.solve(R, B.T @ S_ref)
        # residual at rounding level, and never much worse than SciPy's Schur method
        res, res_ref = _care_residual(A, B, Q, R, S), _care_residual(A, B, Q, R, S_ref)
        assert res <= max(1e-13, 10 * res_ref), (n, m, res, res_ref)
        # agreement to what the conditioning of the problem allows (SciPy's own error included)
        tol = 1e-10 * _cond_scale(S_ref)
        err_S = np.linalg.norm(S - S_ref) / np.linalg.norm(S_ref)
        err_K = np.linalg.norm(K - K_ref) / np.linalg.norm(K_ref)
        worst = max(worst, err_S / tol)
        assert err_S < tol, (n, m, err_S)
        assert err_K < tol, (n, m, err_K)
        assert np.all(E.real < 0)
        if k % 5 == 0:  # python-control on a fifth of them
            Kc, Sc, Ec = control.lqr(A, B, Q, R)
            assert np.linalg.norm(K - Kc) <= tol * np.linalg.norm(Kc)
            assert np.linalg.norm(S - Sc) <= tol * np.linalg.norm(Sc)
            np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(Ec), rtol=1e-6, atol=1e-9)
        count += 1
    assert count == 110


def test_dlqr_random_against_scipy_and_control():
    rng = np.random.default_rng(11)
    count = 0
    for k in range(100):
        n, m = SIZES[k % len(SIZES)]
        A, B, Q, R = _random_system(rng, n, m, discrete=True)
        K, S, E = h.dlqr(A, B, Q, R)
        S_ref = sla.solve_discrete_are(A, B, Q, R)
        K_ref = np.linalg.solve(R + B.T @ S_ref @ B, B.T @ S_ref @ A)
        res, res_ref = _dare_residual(A, B, Q, R, S), _dare_residual(A, B, Q, R, S_ref)
        assert res <= max(1e-13, 10 * res_ref), (n, m, res, res_ref)
        tol = 1e-10 * _cond_scale(S_ref)
        assert np.linalg.norm(S - S_ref) < tol * np.linalg.norm(S_ref), (n, m)
        assert np.linalg.norm(K - K_ref) < tol * np.linalg.norm(K_ref), (n, m)
        assert np.all(np.abs(E) < 1)
        if k % 5 == 0:
            Kc, Sc, Ec = control.dlqr(A, B, Q, R)
            assert np.linalg.norm(K - Kc) <= tol * np.linalg.norm(Kc)
            assert np.linalg.norm(S - Sc) <= tol * np.linalg.norm(Sc)
        count += 1
    assert count == 100  # with the 110 continuous systems: 210 random systems in all


@pytest.mark.parametrize("q,r", [(1.0, 1.0), (4.0, 0.25), (1e-4, 1e3), (1e6, 1e-6)])
def test_scalar_closed_form(q, r):
    K, S, E = h.lqr([[0.0]], [[1.0]], [[q]], [[r]])
    assert S[0, 0] == pytest.approx(np.sqrt(q * r), rel=1e-13)
    assert K[0, 0] == pytest.approx(np.sqrt(q / r), rel=1e-13)
    assert E[0].real == pytest.approx(-np.sqrt(q / r), rel=1e-13)


@pytest.mark.parametrize("a", [-1.0, 0.5, 2.0])
def test_scalar_discrete_closed_form(a):
    q, r = 2.0, 0.5
    K, S, _ = h.dlqr([[a]], [[1.0]], [[q]], [[r]])
    b = r - a * a * r - q
    X = (-b + np.sqrt(b * b + 4 * q * r)) / 2
    assert S[0, 0] == pytest.approx(X, rel=1e-12)
    assert K[0, 0] == pytest.approx(a * X / (r + X), rel=1e-12)


def _oscillator_chain(damping=1e-4, eps_b=1e-3):
    n = 6
    A = np.zeros((n, n))
    for i in range(3):
        w = 1.0 + i
        A[2 * i, 2 * i + 1] = w
        A[2 * i + 1, 2 * i] = -w
        A[2 * i + 1, 2 * i + 1] = -damping
    B = np.array([[0.0], [1.0], [0.0], [eps_b], [0.0], [1.0]])
    Q = np.eye(n)
    Q[2, 2] = Q[3, 3] = 1e-8
    R = np.array([[1e-6]])
    return A, B, Q, R


def test_hard_case_accuracy():
    """Near the stability boundary: lightly damped, weakly controllable, weakly observed modes.
    The refined sign-function solution is at least as accurate as SciPy's Schur method."""
    A, B, Q, R = _oscillator_chain()
    K, S, E = h.lqr(A, B, Q, R)
    S_ref = sla.solve_continuous_are(A, B, Q, R)
    ours, ref = _care_residual(A, B, Q, R, S), _care_residual(A, B, Q, R, S_ref)
    assert ours < 1e-13
    assert ours <= 10 * ref + 1e-15
    assert np.linalg.norm(S - S_ref) < 1e-6 * np.linalg.norm(S_ref)
    # the refinement is what gets there: without it the residual is larger
    _, _, info0 = h._core.care(A, B, Q, R, max_refinements=0)
    _, _, info3 = h._core.care(A, B, Q, R, max_refinements=3)
    assert info3["residual"] < 1e-13 < 1e-12 < info0["residual"]
    # discrete counterpart, poles within about 1e-5 of the unit circle
    Ad, Bd = h.c2d(A, B, 0.05)
    Kd, Sd, Ed = h.dlqr(Ad, Bd, Q, R)
    Sd_ref = sla.solve_discrete_are(Ad, Bd, Q, R)
    assert _dare_residual(Ad, Bd, Q, R, Sd) <= 10 * _dare_residual(Ad, Bd, Q, R, Sd_ref) + 1e-14


def test_not_stabilizable_statuses():
    A = np.diag([1.0, -1.0])
    with pytest.raises(ValueError, match="NotStabilizable"):
        h.lqr(A, [[0.0], [1.0]], np.eye(2), [[1.0]])
    with pytest.raises(ValueError, match="NotStabilizable"):  # nearly: coupling at rounding level
        h.lqr(A, [[1e-13], [1.0]], np.eye(2), [[1.0]])
    # weakly stabilizable (coupling 1e-7): S ~ 1e14, the subspace solve has no digits left
    with pytest.raises(ValueError, match="IllConditioned"):
        h.lqr(A, [[1e-7], [1.0]], np.eye(2), [[1.0]])
    # stabilizable with coupling 1e-3: solved, as SciPy solves it
    B = np.array([[1e-3], [1.0]])
    K, S, E = h.lqr(A, B, np.eye(2), [[1.0]])
    S_ref = sla.solve_continuous_are(A, B, np.eye(2), [[1.0]])
    assert np.all(E.real < 0)
    assert np.linalg.norm(S - S_ref) < 1e-8 * np.linalg.norm(S_ref)
    with pytest.raises(ValueError, match="NotStabilizable"):
        h.dlqr(np.diag([2.0, 0.5]), [[0.0], [1.0]], np.eye(2), [[1.0]])


def test_no_stabilizing_solution():
    # stabilizable, but an undamped mode invisible to Q = 0 sits on the imaginary axis
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    with pytest.raises(ValueError, match="NoStabilizingSolution"):
        h.lqr(A, [[0.0], [1.0]], np.zeros((2, 2)), [[1.0]])
    c, s = np.cos(0.3), np.sin(0.3)
    with pytest.raises(ValueError, match="NoStabilizingSolution"):
        h.dlqr([[c, s], [-s, c]], [[0.0], [1.0]], np.zeros((2, 2)), [[1.0]])


def test_bad_arguments():
    with pytest.raises(ValueError, match="R"):
        h.lqr(np.eye(2), np.ones((2, 1)), np.eye(2), [[0.0]])
    with pytest.raises(ValueError, match="Q"):
        h.lqr(np.eye(2), np.ones((2, 1)), np.diag([1.0, -1.0]), [[1.0]])
    with pytest.raises(ValueError, match="Q must have shape"):
        h.lqr(np.eye(2), np.ones((2, 1)), np.eye(3), [[1.0]])
    with pytest.raises(ValueError, match="between 1 and 12"):
        h.lqr(-np.eye(13), np.ones((13, 1)), np.eye(13), [[1.0]])
    with pytest.raises(ValueError, match="between 1 and 4"):
        h.lqr(-np.eye(6), np.ones((6, 5)), np.eye(6), np.eye(5))
    with pytest.raises(ValueError, match="finite"):
        h.lqr([[np.nan]], [[1.0]], [[1.0]], [[1.0]])


def test_c2d_against_scipy():
    rng = np.random.default_rng(3)
    for n, m in [(1, 1), (2, 1), (4, 3), (6, 2), (12, 4)]:
        A = rng.standard_normal((n, n))
        B = rng.standard_normal((n, m))
        for Ts in (1e-3, 0.1, 2.0):
            Ad, Bd = h.c2d(A, B, Ts)
            Ad_ref, Bd_ref, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, m))), Ts, method="zoh")
            np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-11, atol=1e-13 * np.abs(Ad_ref).max())
            np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-11, atol=1e-13 * np.abs(Bd_ref).max())
    with pytest.raises(ValueError, match="Ts"):
        h.c2d(np.eye(2), np.ones((2, 1)), 0.0)
