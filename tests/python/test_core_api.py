"""The Python API of the core: Params, models, equilibrium, simulate; limiting cases; bad input."""

import math
import pickle

import numpy as np
import pytest
import scipy.linalg

import hitchdyn
from hitchdyn import FIELDS, Params, Status


# ------------------------------------------------------------------ Params
def test_params_fields_derived_and_repr(nominal):
    d = nominal.to_dict()
    assert list(d) == list(FIELDS)
    assert nominal.l1 == pytest.approx(nominal.a1 + nominal.b1)
    assert nominal.l2 == pytest.approx(nominal.a2 + nominal.b2)
    r = repr(nominal)
    assert r.startswith("Params(") and "m2=1200" in r
    assert Params(**d) == nominal and hash(Params(**d)) == hash(nominal)
    assert pickle.loads(pickle.dumps(nominal)) == nominal


def test_params_immutable_and_replace(nominal):
    with pytest.raises(AttributeError):
        nominal.m1 = 1.0
    q = nominal.replace(m2=1500.0)
    assert q.m2 == 1500.0 and nominal.m2 == 1200.0 and q.m1 == nominal.m1
    with pytest.raises(TypeError, match="unknown"):
        nominal.replace(mass=1.0)


@pytest.mark.parametrize("field", [k for k in FIELDS if k != "b2"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_every_bad_field_is_named(nominal, field, bad):
    with pytest.raises(ValueError, match=rf"^{field} = .* is invalid: must be (finite|> 0)"):
        nominal.replace(**{field: bad})


def test_b2_bound_is_l2_positive(nominal):
    assert nominal.replace(b2=0.0).b2 == 0.0
    assert nominal.replace(b2=-0.5).l2 == pytest.approx(nominal.a2 - 0.5)
    with pytest.raises(ValueError, match=r"b2 = .* l2 = a2 \+ b2 must be > 0, so b2 must be > -3.2 m"):
        nominal.replace(b2=-nominal.a2)
    with pytest.raises(ValueError, match="b2 = nan"):
        nominal.replace(b2=math.nan)


def test_params_type_errors(nominal):
    with pytest.raises(TypeError, match="m1 must be a real number"):
        nominal.replace(m1="heavy")
    with pytest.raises(TypeError, match="missing"):
        Params(m1=1.0)
    with pytest.raises(TypeError, match="p must be a hitchdyn.Params"):
        hitchdyn.linear_model(nominal.to_dict(), 10.0)


def test_nominal_is_documented_and_stable_at_120_kph(nominal):
    assert "typical values" in hitchdyn.nominal.__doc__
    A, _ = hitchdyn.linear_model(nominal, hitchdyn.kph(120))
    assert np.linalg.eigvals(A).real.max() < 0


# ------------------------------------------------------------------ bad input at the edge
@pytest.mark.parametrize("u", [0.0, -3.0, 0.49, math.nan, math.inf])
def test_bad_speed(nominal, u):
    with pytest.raises(ValueError, match=r"u = .* m/s is invalid: the forward speed must be finite and >= 0.5 m/s"):
        hitchdyn.linear_model(nominal, u)
    with pytest.raises(ValueError, match=r"u = "):
        hitchdyn.derivatives(nominal, u, np.zeros(4), np.zeros(3))


def test_bad_speed_type(nominal):
    with pytest.raises(TypeError, match="u must be a real number"):
        hitchdyn.linear_model(nominal, "fast")


@pytest.mark.parametrize(
    "x, delta, msg",
    [
        (np.zeros(3), np.zeros(3), r"x must have shape \(4,\), got \(3,\)"),
        (np.zeros((4, 1)), np.zeros(3), r"x must have shape \(4,\), got \(4, 1\)"),
        (np.zeros(4), np.zeros(2), r"delta must have shape \(3,\), got \(2,\)"),
        ([0, math.nan, 0, 0], np.zeros(3), r"x must be finite, got nan at index 1"),
        ([0, 0, 0, math.inf], np.zeros(3), r"x must be finite"),
        ([0, 0, 0, math.pi / 2], np.zeros(3), r"x\[3\] \(theta\) = .* \|theta\| must be < 1.569"),
        ([0, 0, 0, -2.0], np.zeros(3), r"\|theta\| must be <"),
        (np.zeros(4), [math.nan, 0, 0], r"delta must be finite"),
        (np.zeros(4), [0, 2.0, 0], r"delta\[1\] = 2 rad is invalid: \|steer\| must be < pi/2"),
    ],
)
def test_bad_state_and_input(nominal, x, delta, msg):
    for f in (hitchdyn.derivatives, hitchdyn.linearize, hitchdyn.forces):
        with pytest.raises(ValueError, match=msg):
            f(nominal, 20.0, x, delta)


def test_bad_model_name(nominal):
    with pytest.raises(ValueError, match="model = 'fancy' is invalid"):
        hitchdyn.derivatives(nominal, 20.0, np.zeros(4), np.zeros(3), model="fancy")


def test_bad_simulation_grids(nominal):
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match=r"t must be strictly increasing: t\[5\]"):
        tb = t.copy()
        tb[5] = tb[4]
        hitchdyn.simulate(nominal, 20.0, np.zeros(4), tb, np.zeros((11, 3)))
    with pytest.raises(ValueError, match=r"delta must have shape \(11, 3\), got \(10, 3\)"):
        hitchdyn.simulate(nominal, 20.0, np.zeros(4), t, np.zeros((10, 3)))
    with pytest.raises(ValueError, match=r"t must hold at least 2 samples"):
        hitchdyn.simulate(nominal, 20.0, np.zeros(4), t[:1], np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"t must have shape \(N,\)"):
        hitchdyn.simulate(nominal, 20.0, np.zeros(4), t.reshape(1, -1), np.zeros(3))
    with pytest.raises(ValueError, match="theta_limit = 2 rad is invalid"):
        hitchdyn.simulate(nominal, 20.0, np.zeros(4), t, np.zeros(3), theta_limit=2.0)
    with pytest.raises(ValueError, match="x0 must be finite"):
        hitchdyn.simulate(nominal, 20.0, [0, 0, math.nan, 0], t, np.zeros(3))
    with pytest.raises(ValueError, match=r"delta\[3, 0\] = nan|delta must be finite"):
        d = np.zeros((11, 3))
        d[3, 0] = math.nan
        hitchdyn.simulate(nominal, 20.0, np.zeros(4), t, d)


def test_equilibrium_past_the_fold_names_the_fold(nominal):
    with pytest.raises(ValueError, match=r"no equilibrium on the physical branch .* folds at about 0\.\d+ of this steer"):
        hitchdyn.equilibrium(nominal, hitchdyn.kph(60), [0.3, 0.0, 0.0])


# ------------------------------------------------------------------ models
def test_linear_model_is_jacobian_at_straight_running(nominal):
    for u in (5.0, 20.0, 33.0):
        A, B = hitchdyn.linear_model(nominal, u)
        for model in ("nonlinear", "exact"):
            J, Jd = hitchdyn.linearize(nominal, u, np.zeros(4), np.zeros(3), model=model)
            np.testing.assert_allclose(J, A, rtol=0, atol=1e-12 * np.abs(A).max())
            np.testing.assert_allclose(Jd, B, rtol=0, atol=1e-12 * np.abs(B).max())


@pytest.mark.parametrize("model", ["nonlinear", "exact"])
def test_jacobians_against_central_differences(nominal, rng, model):
    u = 15.0
    for _ in range(20):
        x = np.array([rng.uniform(-1, 1), rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-1.0, 1.0)])
        d = rng.uniform(-0.1, 0.1, 3)
        J, Jd = hitchdyn.linearize(nominal, u, x, d, model=model)
        h = 1e-6
        Jn = np.column_stack([(hitchdyn.derivatives(nominal, u, x + h * e, d, model=model)
                               - hitchdyn.derivatives(nominal, u, x - h * e, d, model=model)) / (2 * h) for e in np.eye(4)])
        Jdn = np.column_stack([(hitchdyn.derivatives(nominal, u, x, d + h * e, model=model)
                                - hitchdyn.derivatives(nominal, u, x, d - h * e, model=model)) / (2 * h) for e in np.eye(3)])
        # central differences with h = 1e-6: error ~ h^2 |f'''| + eps |f| / h, about 1e-9 relative here
        assert np.linalg.norm(J - Jn) / np.linalg.norm(J) < 1e-7
        assert np.linalg.norm(Jd - Jdn) / np.linalg.norm(Jd) < 1e-7


@pytest.mark.parametrize("model", ["linear", "nonlinear", "exact"])
def test_mirror_symmetry(nominal, rng, model):
    for _ in range(50):
        x = np.array([rng.uniform(-1, 1), rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-1.0, 1.0)])
        d = rng.uniform(-0.1, 0.1, 3)
        f = hitchdyn.derivatives(nominal, 25.0, x, d, model=model)
        g = hitchdyn.derivatives(nominal, 25.0, -x, -d, model=model)
        np.testing.assert_allclose(g, -f, rtol=1e-14, atol=1e-14 * np.abs(f).max())


def test_trailer_vanishing_limit_converges_to_bicycle_plus_kinematic_lag(nominal):
    """m2, Iz2 -> 0: poles -> bicycle pair, -u/l2, and one pole running off to -inf."""
    u = 25.0
    Ab, _ = hitchdyn.bicycle_model(nominal, u)
    expected = np.concatenate([np.linalg.eigvals(Ab), [-u / nominal.l2]])
    errors, fastest = [], []
    for eps in (1e-1, 1e-2, 1e-3, 1e-4):
        q = nominal.replace(m2=nominal.m2 * eps, Iz2=nominal.Iz2 * eps)
        ev = np.linalg.eigvals(hitchdyn.linear_model(q, u)[0])
        fast = ev[np.argmin(ev.real)]
        rest = np.delete(ev, np.argmin(ev.real))
        errors.append(max(np.min(np.abs(rest - z)) for z in expected))
        fastest.append(fast.real)
    # first-order convergence in the trailer's mass scale, fast pole ~ 1/eps
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios > 8.0), errors
    assert errors[-1] < 2e-3
    assert np.all(np.diff(fastest) < 0) and fastest[-1] < -1e4


# ------------------------------------------------------------------ simulation
def test_simulate_linear_matches_matrix_exponential(nominal):
    u = 30.0
    A, B = hitchdyn.linear_model(nominal, u)
    x0 = np.array([0.2, 0.05, -0.02, 0.01])
    d = np.array([0.01, -0.004, 0.0])
    t = np.linspace(0.0, 2.0, 401)
    r = hitchdyn.simulate(nominal, u, x0, t, d, model="linear", forces=False)
    M = np.zeros((7, 7))
    M[:4, :4] = A
    M[:4, 4:] = B
    z = np.array([scipy.linalg.expm(M * tk) @ np.concatenate([x0, d]) for tk in t])[:, :4]
    assert r.ok and r.x.shape == (401, 4) and r.forces is None
    # RK4's global error bound for x' = A x: T |lam| (h |lam|)^4 / 120 times the size of the solution
    lam = np.abs(np.linalg.eigvals(A)).max()
    h = t[1] - t[0]
    bound = t[-1] * lam * (h * lam) ** 4 / 120 * np.abs(z).max()
    err = np.abs(r.x - z).max()
    assert err < bound, (err, bound)


@pytest.mark.parametrize("model", ["linear", "nonlinear", "exact"])
def test_rk4_fourth_order(nominal, model):
    u = 10.0
    x0 = np.array([0.0, 0.0, 0.6, 0.2])
    d = np.array([0.1, 0.0, 0.0])

    def end(n):
        t = np.linspace(0.0, 2.0, n + 1)
        return hitchdyn.simulate(nominal, u, x0, t, d, model=model, forces=False).x[-1]

    a, b, c = end(100), end(200), end(400)
    order = math.log2(np.linalg.norm(a - b) / np.linalg.norm(b - c))
    assert 3.8 < order < 4.3, order


def test_simulate_result_fields_and_pose(nominal):
    u = 20.0
    t = np.arange(0.0, 5.0, 0.002)
    r = hitchdyn.simulate(nominal, u, np.zeros(4), t, [0.0, 0.0, 0.0])
    assert r.ok and r.status == Status.Ok
    # straight running: the car moves along X at u, the trailer follows c + a2 behind
    np.testing.assert_allclose(r.pose[:, 0], u * t, rtol=1e-12)
    np.testing.assert_allclose(r.trailer_pose[:, 0], u * t - nominal.c - nominal.a2, rtol=0, atol=1e-9)
    assert r.state_names == ("v", "r", "phi", "theta") and r.state_units[3] == "rad"
    assert r.forces.shape == (t.size, 9) and r.force_names[3] == "Fyf"
    # steady left turn: the heading grows at the yaw rate; forces consistent with the equilibrium
    d = [0.03, 0.0, 0.0]
    r = hitchdyn.simulate(nominal, u, hitchdyn.equilibrium(nominal, u, d), t, d)
    assert np.abs(r.x - r.x[0]).max() < 1e-9
    np.testing.assert_allclose(r.pose[:, 2], r.x[0, 1] * t, rtol=1e-9)
    ay = r.force("ay")
    np.testing.assert_allclose(ay, u * r.x[0, 1], rtol=1e-9)
    # total lateral force balances the combination's centripetal force (paper's row 1)
    f = hitchdyn.forces(nominal, u, r.x[0], d)
    total = f["Fyf"] + f["Fyr"] + f["Fyt"] * math.cos(r.x[0, 3])
    assert total == pytest.approx((nominal.m1 + nominal.m2) * ay[0], rel=1e-9)


def test_simulation_stops_at_the_jackknife_limit(nominal):
    t = np.arange(0.0, 10.0, 0.001)
    r = hitchdyn.simulate(nominal, 3.0, np.zeros(4), t, [0.6, 0.0, 0.0], theta_limit=math.radians(30))
    assert r.status == Status.HitchAngleLimit and r.stopped_early
    assert 1 < r.t.size < t.size and r.x.shape == (r.t.size, 4)
    assert abs(r.x[-1, 3]) > math.radians(30) >= abs(r.x[-2, 3])
    assert r.t_stop == pytest.approx(r.t[-1])
    assert np.isfinite(r.x).all()
