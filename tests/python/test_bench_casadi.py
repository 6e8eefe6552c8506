"""The CasADi peer of the benchmarks (bench/casadi_model.py): the paper's model (A1) written in
CasADi symbolics from docs/model.md agrees with hitchdyn's derivatives and Jacobians to 1e-12
(relative to max(1, |value|)) at random states and inputs, and its check fails on a wrong model."""

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

import hitchdyn  # noqa: E402


@pytest.fixture()
def cm(bench_module):
    return bench_module("casadi_model.py")


@pytest.mark.parametrize("u", [5.0, 25.0, 40.0])
def test_casadi_model_equals_hitchdyn(cm, u):
    ef, ej = cm.check(n=25, u=u, seed=int(u))
    assert ef <= 1e-12
    assert ej <= 1e-12


def test_casadi_rk4_step_equals_hitchdyn_simulate(cm):
    p = hitchdyn.nominal()
    _, rk4, _ = cm.functions(p.to_dict(), 25.0)
    t = np.arange(201) * 1e-3
    steer = np.array([0.02, 0.0, 0.0])
    r = hitchdyn.simulate(p, 25.0, np.zeros(4), t, steer, forces=False)
    xs = np.asarray(rk4.mapaccum("sim", 200)(np.zeros(4), steer, 1e-3))
    assert np.max(np.abs(r.x[0])) == 0.0
    assert np.max(np.abs(xs[:, -1])) > 1e-3  # the step response has moved
    np.testing.assert_allclose(xs.T, r.x[1:], rtol=0, atol=1e-12 * np.max(np.abs(r.x)))


def test_check_fails_on_a_wrong_model(cm, capsys):
    right = cm.derivatives_expr

    def wrong(p, u, x, d):
        q = dict(p)
        q["Ct"] = p["Ct"] * (1 + 1e-8)  # a trailer cornering stiffness off by 10 ppb
        return right(q, u, x, d)

    assert cm.main(["--check"]) == 0
    cm.derivatives_expr = wrong
    ef, _ = cm.check(n=5)
    assert ef > cm.TOL
    assert cm.main(["--check"]) == 1
    assert "MISMATCH" in capsys.readouterr().out
