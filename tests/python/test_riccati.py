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
    # weakly stabilizable (coupling 1e-7, 1e-8): S ~ 1e14, 1e16. Refused as IllConditioned before the
    # balancing (the subspace solve had no digits left); balanced, it is solved as SciPy solves it
    for c in (1e-7, 1e-8):
        _check_against_scipy(A, np.array([[c], [1.0]]), np.eye(2), np.eye(1), False, f"coupling {c}")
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


# ----------------------------------------------------------------------------- badly scaled, well-posed problems
# Once refused with NoStabilizingSolution: the sign / doubling iteration stalled at a relative step of
# 2-4e-13, above its stopping tolerance of 1e-13. SciPy solves every one of them.
EPS = np.finfo(float).eps


def _care_res(A, B, Q, R, S):
    """The CARE residual (G X through the gain) and the denominator of its backward error."""
    W = B.T @ S
    K = np.linalg.solve(R, W)
    res = A.T @ S + S @ A - W.T @ K + Q
    D = (np.linalg.norm(Q) + 2 * np.linalg.norm(A) * np.linalg.norm(S) + 2 * np.linalg.norm(B) * np.linalg.norm(S)
         * np.linalg.norm(K) + np.linalg.norm(R) * np.linalg.norm(K) ** 2)
    return res, D, A - B @ K


def _dare_res(A, B, Q, R, S):
    """The DARE residual in closed-loop form and its normalization (tests/cpp/riccati_accuracy.hpp)."""
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
    Acl = A - B @ K
    res = Acl.T @ S @ Acl + K.T @ R @ K - S + Q
    D = (np.linalg.norm(Q) + np.linalg.norm(S) + np.linalg.norm(Acl) ** 2 * np.linalg.norm(S)
         + np.linalg.norm(R) * np.linalg.norm(K) ** 2)
    return res, D, Acl


def _sep_inv(Acl, discrete):
    """||Omega^-1||_2 (Frobenius norms of matrices) of the Riccati operator's linearization at the
    solution, Omega(Z) = Acl' Z + Z Acl (CARE) or Acl' Z Acl - Z (DARE)."""
    n = Acl.shape[0]
    I = np.eye(n)
    Om = np.kron(Acl.T, Acl.T) - np.eye(n * n) if discrete else np.kron(I, Acl.T) + np.kron(Acl.T, I)
    s = np.linalg.svd(Om, compute_uv=False)
    return np.inf if s[-1] == 0 else 1.0 / s[-1]


def _agreement_bound(A, B, Q, R, S, S_ref, discrete):
    """First-order bound on ||S - S_ref|| / ||S_ref||: each solution is within ||Omega^-1|| ||Res|| of
    the exact one (a residual evaluated in double carries rounding of n eps D itself, so no residual
    counts below that), with a factor 10 for the second-order terms and the estimate's rounding."""
    f = _dare_res if discrete else _care_res
    res, D, Acl = f(A, B, Q, R, S)
    res_ref, D_ref, _ = f(A, B, Q, R, S_ref)
    n = A.shape[0]
    r = max(np.linalg.norm(res), n * EPS * D) + max(np.linalg.norm(res_ref), n * EPS * D_ref)
    return 10 * _sep_inv(Acl, discrete) * r / np.linalg.norm(S_ref)


def _check_against_scipy(A, B, Q, R, discrete, what):
    """Ok, a stabilizing solution with its backward error within the a-priori bound 30 n eps, and
    agreement with SciPy within the first-order bound above."""
    n = A.shape[0]
    S, K, info = (h._core.dare if discrete else h._core.care)(A, B, Q, R)
    S_ref = (sla.solve_discrete_are if discrete else sla.solve_continuous_are)(A, B, Q, R)
    res, D, Acl = (_dare_res if discrete else _care_res)(A, B, Q, R, S)
    assert np.linalg.norm(res) / D <= 30 * n * EPS, (what, np.linalg.norm(res) / D)
    E = np.linalg.eigvals(Acl)
    assert (np.all(np.abs(E) < 1) if discrete else np.all(E.real < 0)), what
    err = np.linalg.norm(S - S_ref) / np.linalg.norm(S_ref)
    bound = _agreement_bound(A, B, Q, R, S, S_ref, discrete)
    assert err <= bound, (what, err, bound)
    return err, bound, info


def _nominal(u_kph=120.0):
    A, B = h.linear_model(h.nominal(), h.kph(u_kph))
    return A, B[:, 1:2]


@pytest.mark.parametrize("r", [3e-4, 1e-4, 1e-6])
def test_cheap_control_on_the_nominal_model(r):
    A, B = _nominal()
    Q = np.eye(4)
    _check_against_scipy(A, B, Q, r * np.eye(1), False, f"care R = {r}")
    K, S, E = h.control.lqr(A, B, Q, r * np.eye(1))
    assert np.all(E.real < 0)
    Ad, Bd = h.c2d(A, B, 0.01)
    _check_against_scipy(Ad, Bd, Q, r * np.eye(1), True, f"dare R = {r}")


def test_weights_scaled_by_1e6_on_the_nominal_model():
    A, B = _nominal()
    # (Q = 1e6 I with R = 1e-6 as well is out: SciPy's own solution has a relative residual of 5e-3 there)
    for Q, R in ((1e6 * np.eye(4), np.eye(1)), (np.eye(4), 1e6 * np.eye(1)), (1e6 * np.eye(4), 1e6 * np.eye(1))):
        _check_against_scipy(A, B, Q, R, False, f"care Q {Q[0, 0]:g} R {R[0, 0]:g}")
    # the solution scales with the weights: X(c Q, c R) = c X(Q, R)
    X1, _, _ = h._core.care(A, B, np.eye(4), np.eye(1))
    X6, _, _ = h._core.care(A, B, 1e6 * np.eye(4), 1e6 * np.eye(1))
    np.testing.assert_allclose(X6, 1e6 * X1, rtol=1e-9, atol=1e-9 * 1e6 * np.abs(X1).max())


def test_states_in_milli_units_on_the_nominal_model():
    """x = T x~ with T = 1e-3 I or a mixed diagonal: A~ = T^-1 A T, B~ = T^-1 B, Q~ = T Q T, and the
    solution transforms as X~ = T X T."""
    A, B = _nominal()
    Q, R = np.eye(4), np.eye(1)
    X, K, _ = h._core.care(A, B, Q, R)
    for t in ([1e-3] * 4, [1e-3, 1.0, 1e-3, 1.0], [1e3, 1e-3, 1.0, 1e3]):
        T = np.diag(t)
        Ti = np.diag(1 / np.array(t))
        At, Bt, Qt = Ti @ A @ T, Ti @ B, T @ Q @ T
        _check_against_scipy(At, Bt, Qt, R, False, f"care T = {t}")
        Xt, Kt, _ = h._core.care(At, Bt, Qt, R)
        np.testing.assert_allclose(Ti @ Xt @ Ti, X, rtol=1e-8, atol=1e-10 * np.abs(X).max())
        np.testing.assert_allclose(Kt @ Ti, K, rtol=1e-8, atol=1e-10 * np.abs(K).max())
        Ad, Bd = h.c2d(At, Bt, 0.01)
        _check_against_scipy(Ad, Bd, Qt, R, True, f"dare T = {t}")


def _random_stabilizable(rng, discrete):
    """n 1-8, m 1-3; Gaussian (A, B) (controllable with probability one), A scaled to a spectral
    radius in [0.5, 1.5] when discrete; weights over decades, Q possibly singular; states rescaled by
    a random diagonal similarity of up to 10 either way."""
    n, m = int(rng.integers(1, 9)), int(rng.integers(1, 4))
    A = rng.standard_normal((n, n))
    if discrete:
        A *= rng.uniform(0.5, 1.5) / np.max(np.abs(np.linalg.eigvals(A)))
    else:
        A *= 10 ** rng.uniform(-1, 1)
    B = rng.standard_normal((n, m))
    L = rng.standard_normal((n, int(rng.integers(1, n + 1))))
    Q = L @ L.T * 10 ** rng.uniform(-3, 6)
    Lr = rng.standard_normal((m, m))
    R = (Lr @ Lr.T + 0.1 * np.eye(m)) * 10 ** rng.uniform(-6, 2)
    t = 10 ** rng.uniform(-1, 1, n)
    A, B, Q = A * t[None, :] / t[:, None], B / t[:, None], Q * t[:, None] * t[None, :]
    return A, B, 0.5 * (Q + Q.T), 0.5 * (R + R.T)


@pytest.mark.parametrize("discrete", [False, True])
def test_random_campaign_against_scipy(discrete):
    """300 seeded random problems: every one SciPy solves well (its backward error within 30 n eps and
    its relative residual within the solver's residual_max) is solved with Ok, is stabilizing, has its
    backward error within 30 n eps and agrees with SciPy within the first-order bound; of the others,
    an Ok result meets the same backward-error bound and is stabilizing."""
    rng = np.random.default_rng(2003_1321 + discrete)
    solved, skipped = 0, 0
    for k in range(300):
        A, B, Q, R = _random_stabilizable(rng, discrete)
        n = A.shape[0]
        S_ref = (sla.solve_discrete_are if discrete else sla.solve_continuous_are)(A, B, Q, R)
        res, D, _ = (_dare_res if discrete else _care_res)(A, B, Q, R, S_ref)
        rel = (_dare_residual if discrete else _care_residual)(A, B, Q, R, S_ref)
        what = f"problem {k} n={n} m={B.shape[1]}"
        if np.linalg.norm(res) / D <= 30 * n * EPS and rel <= 1e-8:
            _check_against_scipy(A, B, Q, R, discrete, what)
            solved += 1
            continue
        # SciPy not as accurate: a refusal is allowed, an Ok must be right all the same
        skipped += 1
        try:
            S, K, _ = (h._core.dare if discrete else h._core.care)(A, B, Q, R)
        except h.RiccatiError:
            continue
        res, D, Acl = (_dare_res if discrete else _care_res)(A, B, Q, R, S)
        assert np.linalg.norm(res) / D <= 30 * n * EPS, what
        E = np.linalg.eigvals(Acl)
        assert (np.all(np.abs(E) < 1) if discrete else np.all(E.real < 0)), what
    assert solved + skipped == 300
    assert solved >= 240, (solved, skipped)  # SciPy itself solves most of them well (257 and 298 of 300)
