"""Stability control: reference vehicle, the design of the three schemes, gain schedule, the
real-time controller and the closed loop, against an independent construction in numpy/scipy."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

import control

import hitchdyn as h
from hitchdyn import control as hc
from hitchdyn.control._problem import _cost_grad, _problem
from hitchdyn.control.design import _MASKS

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import reference.model as ref  # noqa: E402

P = h.nominal()
PD = P.to_dict()
U120 = h.kph(120.0)


# ----------------------------------------------------------------------------- reference vehicle
@pytest.mark.parametrize("kph", [10.0, 40.0, 80.0, 120.0, 200.0])
def test_reference_vehicle(kph):
    u = h.kph(kph)
    Kf = hc.zero_sideslip_ratio(P, u)
    assert Kf == pytest.approx(ref.zero_sideslip_ratio(PD, u), rel=1e-12)
    assert Kf == pytest.approx(ref.zero_sideslip_ratio_closed_form(PD, u), rel=1e-12)
    f = hc.hitch_angle_gain(P, u)
    assert f == pytest.approx(ref.hitch_angle_gain_closed_form(PD, u), rel=1e-10)
    sys_ = hc.reference_model(P, u)
    # zero steady sideslip: v_d(0) = 0; r_d(s) of eq. (6)
    dc = control.dcgain(sys_)
    A2, B2 = ref.bicycle_model(PD, u)
    (a11, a12), (a21, a22) = A2
    (b11, b12), (b21, b22) = B2
    assert abs(dc[0]) < 1e-10 * abs(dc[1]) * u
    r_num0 = -Kf * (a11 * b22 - a21 * b12) + a21 * b11 - a11 * b21
    assert dc[1] == pytest.approx(r_num0 / (a11 * a22 - a12 * a21), rel=1e-10)
    tf = control.ss2tf(sys_)
    num_r = np.trim_zeros(np.ravel(tf.num[1][0]), "f")
    np.testing.assert_allclose(num_r, [b21 + Kf * b22, r_num0], rtol=1e-9)


# ----------------------------------------------------------------------------- an independent problem
def _independent_problem(u, weights, rho):
    """The deviation-coordinate LQR problem built here from the reference model only."""
    A, B = ref.linear_model(PD, u)
    A2, B2 = ref.bicycle_model(PD, u)
    Kf = ref.zero_sideslip_ratio(PD, u)
    f = ref.hitch_angle_gain(PD, u)
    Az = sla.block_diag(A, A2)
    bu = np.r_[B[:, 1], 0, 0]
    bd = np.r_[B[:, 0], B2[:, 0] + Kf * B2[:, 1]]
    Ce = np.array([[0, 0, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0], [1, 0, 0, 0, -1, 0], [0, 1, 0, 0, 0, -1]], float)
    De = np.array([0, -f, 0, 0])
    W = np.diag([1.0, *weights])
    # steady state for delta_f = 1 and rear steer k: z = -(Az^-1)(bd + bu k); minimise e'We + rho k^2
    zd, zu = -np.linalg.solve(Az, bd), -np.linalg.solve(Az, bu)
    ks = np.linspace(-2, 2, 4001)
    # exact minimiser of the quadratic, cross-checked on a grid
    me, ne = Ce @ zd + De, Ce @ zu
    kss = -(ne @ W @ me) / (ne @ W @ ne + rho)
    E = me[None, :] + ks[:, None] * ne[None, :]
    grid = np.einsum("ki,ij,kj->k", E, W, E) + rho * ks * ks
    assert abs(ks[int(np.argmin(grid))] - kss) <= 1e-3
    zss = zd + zu * kss
    return Az, bu.reshape(6, 1), Ce, W, kss, zss


def _initial_set(zss):
    """Initial deviations and their weights: the step (-zss) plus 1 % of a step-sized deviation of
    every state (the documented X0 = s s' + 0.01 D of hitchdyn.control)."""
    s = -zss
    l1 = PD["a1"] + PD["b1"]
    r_t = abs(s[1])
    v_t = max(abs(s[0]), l1 * r_t)
    d = np.array([v_t, r_t, r_t, abs(s[3]), v_t, r_t])
    Z0 = np.column_stack([s, np.diag(d)])
    wts = np.r_[1.0, np.full(6, 0.01)]
    return Z0, wts


def test_full_scheme_is_the_lqr_of_the_deviation_problem():
    weights, rho = hc.default_weights()
    for kph in (40.0, 120.0):
        u = h.kph(kph)
        d = hc.design(P, u, "full")
        Az, bu, Ce, W, kss, zss = _independent_problem(u, weights, rho)
        K, S, E = control.lqr(Az, bu, Ce.T @ W @ Ce, [[rho]])
        np.testing.assert_allclose(d.K_dev, K.ravel(), rtol=1e-7, atol=1e-9 * np.abs(K).max())
        assert d.kss == pytest.approx(kss, rel=1e-9)
        Z0, wts = _initial_set(zss)
        assert d.cost == pytest.approx(float(sum(w * z @ S @ z for w, z in zip(wts, Z0.T))), rel=1e-8)
        # the physical law reaches the chosen steady state: K_ff = k_ss + K_dev z_ss
        assert d.Kff == pytest.approx(kss + K.ravel() @ zss, rel=1e-8)
        np.testing.assert_allclose(d.Kref, -K.ravel()[4:], rtol=1e-7, atol=1e-12)
        assert np.all(d.poles.real < 0)


def _simpson(g, dt):
    return float(dt / 3 * (g[0] + g[-1] + 4 * g[1:-1:2].sum() + 2 * g[2:-1:2].sum()))


def _simulated_cost(u, weights, rho, K):
    """Step-steer cost by simulating the deviation system (exact steps e^{Acl dt}) and integrating
    the cost by Simpson's rule: 0.2 s at dt = 1e-5 s for the fast poles, then 24 s at dt = 2e-3 s."""
    Az, bu, Ce, W, kss, zss = _independent_problem(u, weights, rho)
    Acl = Az - bu @ K.reshape(1, 6)
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        return math.inf
    M = Ce.T @ W @ Ce + rho * np.outer(K, K)
    Z0, wts = _initial_set(zss)
    z = Z0.copy()  # the 7 initial deviations, simulated together
    total = 0.0
    for dt, n in ((1e-5, 20000), (2e-3, 12000)):
        Phi = sla.expm(Acl * dt)
        b = 500  # steps per block: Z[block] = [Phi^0 .. Phi^(b-1)] z_start
        Pw = np.empty((b, 6, 6))
        Pw[0] = np.eye(6)
        for j in range(1, b):
            Pw[j] = Phi @ Pw[j - 1]
        Phib = Phi @ Pw[-1]
        rows = []
        for _ in range(n // b):
            rows.append(Pw @ z)  # (b, 6, 7)
            z = Phib @ z
        Z = np.concatenate(rows + [z[None]])  # n + 1 samples
        g = (Z * np.matmul(M, Z)).sum(axis=1) @ wts
        total += _simpson(g, dt)
    return total


@pytest.mark.parametrize("scheme", ["vehicle", "trailer"])
def test_structured_gain_is_a_local_minimum_of_the_simulated_cost(scheme):
    weights, rho = hc.default_weights()
    d = hc.design(P, U120, scheme)
    K = d.K_dev
    free = np.array(list(_MASKS[scheme]) + [1, 1], bool)
    assert np.all(K[~free] == 0)
    J0 = _simulated_cost(U120, weights, rho, K)
    assert J0 == pytest.approx(d.cost, rel=1e-6)  # the Lyapunov cost is the simulated cost
    rng = np.random.default_rng(5)
    dirs = [np.eye(6)[i] for i in np.flatnonzero(free)]
    dirs.append(rng.standard_normal(6) * free)
    for e in dirs:
        scale = np.abs(K) + 1e-3 * np.abs(K).max()
        step = 0.02 * e * scale
        Jp = _simulated_cost(U120, weights, rho, K + step)
        Jm = _simulated_cost(U120, weights, rho, K - step)
        assert Jp > J0 and Jm > J0, (e, Jp - J0, Jm - J0)
    # and the cost is not flat there: the curvature shows at this step size
    assert min(Jp, Jm) - J0 > 1e-6 * J0


def test_gradient_against_finite_differences():
    weights, rho = hc.default_weights()
    prob = _problem(P, U120, weights, rho)
    K = hc.design(P, U120, "full").K_dev * 0.7
    J, G = _cost_grad(prob, K)
    for i in range(6):
        hstep = 1e-4 * max(abs(K[i]), 1e-3)
        e = np.zeros(6)
        e[i] = hstep
        fd = (_cost_grad(prob, K + e)[0] - _cost_grad(prob, K - e)[0]) / (2 * hstep)
        # central differences: truncation ~ h^2, rounding ~ 1e-13 J / h; both far below this
        assert abs(G[i] - fd) <= 1e-4 * abs(fd) + 1e-7 * np.max(np.abs(G)), (i, G[i], fd)


@pytest.mark.parametrize("kph", [30.0, 80.0, 120.0])
def test_full_state_has_the_lowest_cost(kph):
    u = h.kph(kph)
    c = {s: hc.design(P, u, s).cost for s in ("vehicle", "trailer", "full")}
    assert c["full"] < c["vehicle"] and c["full"] < c["trailer"]


def test_schedules_for_the_nominal_set():
    speeds = np.arange(10.0, 131.0, 20.0) / 3.6
    for scheme in ("vehicle", "trailer", "full"):
        s = hc.design_schedule(P, speeds, scheme)
        assert s.Kx.shape == (speeds.size, 4)
        for d in s.designs:
            assert np.all(d.poles.real < 0)
            assert np.all(np.isfinite(d.K_dev))
            if scheme != "full":
                assert d.gradient < 1e-5
        mask = np.array(_MASKS[scheme], bool)
        assert np.all(s.Kx[:, ~mask] == 0)
        # interpolation: at a design speed the schedule returns that design
        Kx, Kr, Kff = s.gains(speeds[2])
        np.testing.assert_allclose(Kx, s.designs[2].Kx)
        assert Kff == pytest.approx(s.designs[2].Kff)


def test_heavier_hitch_rate_weight_damps_the_trailer_more():
    from hitchdyn import modal

    w, rho = hc.default_weights()
    for scheme in ("trailer", "full"):
        z = [modal(hc.design(P, U120, scheme, tuple(x * f for x in w), rho).closed_loop).pair("trailer")[1]
             for f in (1.0, 0.1, 0.01)]
        assert z[0] < z[1] < z[2], (scheme, z)


def test_default_weights_are_brysons_rule_of_the_default_limits():
    """w_i = phi_max^2 / e_i,max^2 and rho = phi_max^2 / delta_r,max^2, limits per unit front step in SI."""
    lim = hc.DEFAULT_LIMITS
    deg = math.pi / 180.0
    phi, th, v, r, dr = 1.0 * deg / deg, 0.5 * deg / deg, 0.2 / deg, 0.5 * deg / deg, 1.0 * deg / deg
    assert (lim.hitch_rate_deg_s, lim.hitch_angle_deg, lim.sideslip_m_s, lim.yaw_rate_deg_s, lim.rear_steer_deg) == \
        (1.0, 0.5, 0.2, 0.5, 1.0)
    w, rho = hc.default_weights()
    assert w == pytest.approx((phi ** 2 / th ** 2, phi ** 2 / v ** 2, phi ** 2 / r ** 2), rel=1e-15)
    assert rho == pytest.approx(phi ** 2 / dr ** 2, rel=1e-15)
    assert hc.default_weights("stability_first") == hc.STABILITY_FIRST_LIMITS.weights()
    # design(limits=...) is design(weights=..., rho=...) with those weights
    d1 = hc.design(P, U120, "full", limits="stability_first")
    w2, r2 = hc.default_weights("stability_first")
    d2 = hc.design(P, U120, "full", weights=w2, rho=r2)
    np.testing.assert_array_equal(d1.K_dev, d2.K_dev)
    with pytest.raises(h.ParameterError, match="limits"):
        hc.design(P, U120, "full", limits="aggressive")
    with pytest.raises(h.ParameterError, match="rear_steer_deg"):
        hc.Limits(1.0, 0.5, 0.2, 0.5, 0.0)
    with pytest.raises(TypeError, match="sideslip_m_s"):
        hc.Limits(1.0, 0.5, "0.2", 0.5, 1.0)


def test_default_design_numbers_in_the_docs():
    """The numbers docs/controller.md quotes for the nominal set at 120 km/h (default limits)."""
    from hitchdyn import modal

    A, _ = h.linear_model(P, U120)
    z_open = modal(A).pair("trailer")[1]
    z = {s: modal(hc.design(P, U120, s).closed_loop).pair("trailer")[1] for s in ("vehicle", "trailer", "full")}
    assert 0.21 < z_open < 0.23
    assert 0.20 < z["vehicle"] < 0.23 and 0.52 < z["trailer"] < 0.56 and 0.54 < z["full"] < 0.58, z


def test_rho_and_weights_are_checked():
    with pytest.raises(ValueError, match="rho"):
        hc.design(P, U120, "full", weights=(1, 1, 1), rho=0.0)
    with pytest.raises(ValueError, match="w2"):
        hc.design(P, U120, "full", weights=(1, -1, 1), rho=1.0)
    with pytest.raises(ValueError, match="scheme"):
        hc.design(P, U120, "rear")


# ----------------------------------------------------------------------------- controller
@pytest.fixture(scope="module")
def full_schedule():
    return hc.design_schedule(P, np.arange(20.0, 141.0, 20.0) / 3.6, "full")


def test_controller_statuses(full_schedule):
    S = h.Status
    c = hc.Controller(P, full_schedule, Ts=1e-3, max_angle=0.05, max_rate=0.5)
    dr, st = c.tick([0.0, 0.01, 0.0, 0.0], 0.0, U120)
    assert st in (S.Ok, S.CommandSaturated) and np.isfinite(dr)
    dr, st = c.tick([np.nan, 0.0, 0.0, 0.0], 0.0, U120)
    assert st == S.FallbackMeasurement and np.isfinite(dr)
    dr, st = c.tick([0.0, 0.0, 0.0, 0.0], np.inf, U120)
    assert st == S.FallbackMeasurement and np.isfinite(dr)
    dr, st = c.tick([0.0, 0.0, 0.0, 0.0], 0.0, h.kph(200.0))
    assert st == S.FallbackSpeed and np.isfinite(dr)
    c.reset()
    dr, st = c.tick([0.0, 0.0, 0.0, 0.5], 0.0, U120)  # a big hitch angle: rate limit binds
    assert st == S.CommandSaturated and abs(dr) == pytest.approx(0.5e-3)
    # the C++ interpolation is the schedule's
    for u in np.array([25.0, 77.0, 133.0]) / 3.6:
        Kx, Kr, Kff = c.gains(u)
        Kx2, Kr2, Kff2 = full_schedule.gains(u)
        np.testing.assert_allclose(Kx, Kx2, rtol=1e-13)
        assert Kff == pytest.approx(Kff2, rel=1e-13)
    with pytest.raises(ValueError, match="Ts"):
        hc.Controller(P, full_schedule, Ts=0.0)
    with pytest.raises(ValueError, match="max_angle"):
        hc.Controller(P, full_schedule, max_angle=2.0)


def test_closed_loop_matches_an_independent_discrete_simulation(full_schedule):
    """C++ closed loop (linear plant, RK4, controller at 2 ms with ZOH, ideal actuator) against the same loop in numpy."""
    u, dt, Ts = U120, 1e-3, 2e-3
    c = hc.Controller(P, full_schedule, Ts=Ts, max_angle=0.2, max_rate=10.0)
    t = np.arange(0.0, 2.0 + dt / 2, dt)
    df = np.where(t > 0.0, math.radians(1.0), 0.0)
    res = hc.simulate_closed_loop(P, u, c, t, df, model="linear", actuator=hc.Actuator.ideal())
    assert res.plant_status == h.Status.Ok and res.x.shape == (t.size, 4)
    A, B = ref.linear_model(PD, u)
    Ad, bd = ref.reference_zoh(PD, u, Ts)
    Kx, Kr, Kff = full_schedule.gains(u)
    x, xr, dr = np.zeros(4), np.zeros(2), 0.0
    X = np.zeros((t.size, 4))
    f = lambda x, d: A @ x + B @ d  # noqa: E731
    for k in range(t.size):
        if k % 2 == 0:
            target = Kff * df[k] + Kr @ xr - Kx @ x
            dr = float(np.clip(target, dr - 10.0 * Ts, dr + 10.0 * Ts))
            dr = float(np.clip(dr, -0.2, 0.2))
            xr = Ad @ xr + bd * df[k]
        X[k] = x
        d = np.array([df[k], dr, 0.0])
        k1 = f(x, d); k2 = f(x + dt / 2 * k1, d); k3 = f(x + dt / 2 * k2, d); k4 = f(x + dt * k3, d)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(res.x, X, rtol=1e-9, atol=1e-12)


def test_closed_loop_reaches_the_designed_steady_state(full_schedule):
    u = U120
    d = hc.design(P, u, "full")
    s = hc.fixed_schedule(d, [h.kph(100.0), h.kph(140.0)])
    c = hc.Controller(P, s, Ts=1e-3, max_angle=0.2, max_rate=10.0)
    t = np.arange(0.0, 15.0, 1e-3)
    step = math.radians(0.5)
    df = np.full_like(t, step)
    res = hc.simulate_closed_loop(P, u, c, t, df, model="linear")
    zss = d._problem.zss * step
    np.testing.assert_allclose(res.x[-1], zss[:4], rtol=1e-5, atol=1e-9)
    assert res.delta_r[-1] == pytest.approx(d.kss * step, rel=1e-5)
    # the nonlinear model at this small steer ends close to it too
    res_nl = hc.simulate_closed_loop(P, u, c, t, df, model="nonlinear")
    np.testing.assert_allclose(res_nl.x[-1], zss[:4], rtol=2e-2, atol=1e-6)


def test_fallback_in_the_closed_loop_is_finite(full_schedule):
    c = hc.Controller(P, full_schedule, Ts=1e-3)
    t = np.arange(0.0, 0.5, 1e-3)
    df = np.full_like(t, 0.01)
    res = hc.simulate_closed_loop(P, h.kph(160.0), c, t, df)  # above the schedule: fallback throughout
    assert np.all(res.tick_status == int(h.Status.FallbackSpeed))
    assert np.all(res.delta_r == 0.0) and res.warnings == res.ticks


def test_control_study_runs(full_study):
    # the control part of the whole study (conftest's full_study, shared with test_figures.py)
    ids = [f.id for f in full_study.findings]
    for want in ("F10", "F11", "F12", "F11b", "F12b", "F13", "T1 (default limits)", "T2 (default limits)",
                 "T1 (stability-first limits)", "T2 (stability-first limits)", "A1", "M1", "L1",
                 "F13 (caravan_single_axle)", "T3 (caravan_single_axle)", "F13 (caravan_twin_axle)",
                 "T3 (caravan_twin_axle)"):
        assert want in ids, want
    pngs = sorted(full_study.out.glob("*.png"))
    assert len(pngs) == len(full_study.saved)
    for f in pngs:
        assert f.stat().st_size > 10_000, f.name
    for f in full_study.findings:
        assert all(isinstance(v, (float, int, bool)) for v in f.measured.values()), f.id


# ---------------------------------------------------------------------------- an unstable reference
def _reference_abscissa(p, u):
    return float(np.max(np.linalg.eigvals(hc.reference_model(p, u).A).real))


def test_a_schedule_speed_with_an_unstable_reference_is_refused_at_setup():
    # An oversteering car (Cr = 60 kN/rad): the car alone (eq. 5; the zero-sideslip rear steer is a
    # feedforward and leaves its poles alone) diverges above u_c = sqrt(Cf Cr l1^2 / (m1 (a1 Cf - b1 Cr))),
    # the bicycle model's critical speed, derived by hand. Its reference used to diverge in the
    # controller and hold the command at max_angle (CommandSaturated) for as long as it ran.
    q = P.replace(Cr=60000.0)
    l1 = q.a1 + q.b1
    u_c = math.sqrt(q.Cf * q.Cr * l1 ** 2 / (q.m1 * (q.a1 * q.Cf - q.b1 * q.Cr)))
    assert _reference_abscissa(q, 0.999 * u_c) < 0 < _reference_abscissa(q, 1.001 * u_c)
    zeros = dict(scheme="full", Kx=np.zeros((2, 4)), Kref=np.zeros((2, 2)), Kff=np.zeros(2), designs=())
    above = hc.GainSchedule(speeds=np.array([10.0, 1.01 * u_c]), **zeros)
    with pytest.raises(ValueError, match=r"^speeds\[1\] = \S+ m/s is invalid: the reference vehicle \(eq\. 5\) is not stable"):
        h.Controller(q, above)
    below = hc.GainSchedule(speeds=np.array([10.0, 0.99 * u_c]), **zeros)
    c = h.Controller(q, below)
    assert c.tick(np.zeros(4), 0.01, 0.99 * u_c)[1] in (h.Status.Ok, h.Status.CommandSaturated)


def test_the_reference_loses_stability_only_with_rising_speed():
    # what lets the setup check the schedule's speeds alone: det A of eq. (5) falls with u
    # (Cf Cr l1^2 / (m1 Iz1 u^2) - (a1 Cf - b1 Cr) / Iz1) and its trace is negative, so a schedule
    # stable at its points is stable between them; checked on random car sets
    rng = np.random.default_rng(20030321)
    u = np.linspace(1.0, 80.0, 200)
    for _ in range(50):
        q = P.replace(m1=rng.uniform(900, 2500), Iz1=rng.uniform(1000, 5000), a1=rng.uniform(0.9, 1.8),
                      b1=rng.uniform(0.9, 1.8), Cf=rng.uniform(4e4, 2e5), Cr=rng.uniform(4e4, 2e5))
        A = [hc.reference_model(q, float(v)).A for v in u]
        assert np.all(np.diff([np.linalg.det(a) for a in A]) < 0)
        assert all(np.trace(a) < 0 for a in A)


# ---------------------------------------------------------------------------- the one Lyapunov solver
def test_core_lyapunov_against_scipy():
    # the design's Lyapunov equations go through the core's solver; SciPy solves them independently
    from hitchdyn import _core
    rng = np.random.default_rng(7)
    for n in (1, 2, 4, 6, 12):
        for _ in range(10):
            A = rng.standard_normal((n, n))
            A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.1, 2.0)) * np.eye(n)  # stable
            C = rng.standard_normal((n, n))
            C = C @ C.T
            X = _core.lyapunov(A, C)
            Xs = sla.solve_continuous_lyapunov(A.T, -C)
            assert np.linalg.norm(X - Xs) <= 1e-10 * np.linalg.norm(Xs)
            assert np.linalg.norm(A.T @ X + X @ A + C) <= 1e-11 * (np.linalg.norm(C) + 2 * np.linalg.norm(A) * np.linalg.norm(X))
            Ad = A / (1.1 * np.max(np.abs(np.linalg.eigvals(A))))  # |lambda| < 1
            Xd = _core.lyapunov(Ad, C, discrete=True)
            assert np.linalg.norm(Xd - sla.solve_discrete_lyapunov(Ad.T, C)) <= 1e-9 * np.linalg.norm(Xd)
    # singular: eigenvalues +1 and -1 sum to zero; a non-square A is refused naming it
    assert _core.lyapunov(np.diag([1.0, -1.0]), np.eye(2)) is None
    with pytest.raises(ValueError, match="^A must be a square"):
        _core.lyapunov(np.zeros((2, 3)), np.eye(2))


def test_step_cost_refuses_a_gain_whose_closed_loop_overflows():
    # found by the fuzz harness: K = 1e308 made A - B K overflow (a RuntimeWarning, then eigvals of inf)
    d = h.design(h.nominal(), 2.0, "full")
    with pytest.raises(h.ParameterError, match=r"^step_cost: K = .* overflows .*\(NonFinite\)$") as e:
        hc.step_cost(d, K=np.full(6, 1e308))
    assert e.value.field == "K"
    assert math.isfinite(hc.step_cost(d)) and hc.step_cost(d) > 0
