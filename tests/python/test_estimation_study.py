"""The machinery of the estimation study (F14-F16): the loops broken at the rear-steer input and
their margins, the damping fit, the cost of a run, and the study's wiring. The findings' outcomes are
not asserted here."""

import math
import sys
import types

import numpy as np
import pytest
import scipy.linalg

import hitchdyn as h
from hitchdyn import study
from hitchdyn._estimation_loops import (continuous_loop, loop_margins, lqg_loop, pair_damping, state_feedback_loop,
                                        step_cost_of_run)
from hitchdyn.estimation import ProcessNoise, default_sensors, design

P0 = h.nominal()
U = 120 / 3.6
NOISE = ProcessNoise(200.0, 150.0, 20.0)


@pytest.fixture(scope="module")
def loops():
    Kx = h.design(P0, U, "full").Kx
    d = design(P0, U, default_sensors(hitch_angle=True), NOISE, ("gyro_bias", "acc_bias"))
    return d, Kx


def test_lqr_loop_meets_the_lqr_guarantee_where_the_open_loop_is_unstable():
    """A continuous single-input LQR loop has |1 + L(jw)| >= 1 (Kalman's return-difference
    inequality), hence an infinite upward gain margin, at least 6 dB downward and 60 deg of phase.
    The caravan preset at 120 km/h is unstable in the open loop, so the downward margin is finite;
    closing the loop just inside and just beyond it confirms it by the poles."""
    p = h.presets()["caravan_single_axle"]
    A, B = h.linear_model(p, U)
    assert np.max(np.linalg.eigvals(A).real) > 0
    Kx = h.design(p, U, "full").Kx
    L = continuous_loop(A, B[:, 1], Kx)
    w = np.logspace(-3, 4, 2000)
    assert np.min(np.abs(1 + L.response(w))) >= 1 - 1e-9
    m = loop_margins(L)
    assert m.stable and m.gain_up_db == math.inf and m.phase_deg >= 60.0
    assert 6.0 <= m.gain_down_db < math.inf
    g = 10 ** (-m.gain_down_db / 20)
    assert L.stable(1.02 * g) and not L.stable(0.98 * g)


def test_gain_margin_up_agrees_with_the_poles(loops):
    d, Kx = loops
    L = lqg_loop(d, Kx, "tyre")
    m = loop_margins(L)
    assert m.stable and math.isfinite(m.gain_up_db)
    g = 10 ** (m.gain_up_db / 20)
    assert L.stable(0.98 * g) and not L.stable(1.02 * g)


def test_with_the_measured_steer_the_lqg_loop_is_the_state_feedback_loop(loops):
    """The estimator told the steer the plant gets: its error is driven by nothing the loop does, so
    the loop transfer at the input is K_x (zI - Ad)^-1 b (derived in _estimation_loops)."""
    d, Kx = loops
    w = np.logspace(-2, math.log10(0.99 * math.pi / d.Ts), 300)
    a = lqg_loop(d, Kx, "measured").response(w)
    b = state_feedback_loop(d, Kx).response(w)
    np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-12)
    # the tyre-side loop differs where the estimator matters
    assert np.max(np.abs(lqg_loop(d, Kx, "tyre").response(w) - b)) > 1e-3


def test_closed_lqg_loop_has_the_separation_poles(loops):
    """Closed, both break points give the same loop, whose poles are those of state feedback
    eig(Ad - b K_x), of the estimation error eig((I - K C) Ad) and the delay state's 0."""
    d, Kx = loops
    n = len(d.states)
    sf = np.linalg.eigvals(d.Ad[:4, :4] - np.outer(d.Bd[:4, 1], Kx))
    err = np.linalg.eigvals((np.eye(n) - d.K @ d.C) @ d.Ad)
    want = np.sort_complex(np.r_[sf, err, 0.0])
    for where in ("tyre", "measured"):
        got = np.sort_complex(np.linalg.eigvals(lqg_loop(d, Kx, where).closed()))
        np.testing.assert_allclose(got, want, atol=1e-7)
    with pytest.raises(ValueError, match="where"):
        lqg_loop(d, Kx, "hitch")


def test_pair_damping_recovers_a_damped_sinusoid():
    t = np.arange(0.0, 5.0, 1e-3)
    f, zeta = 0.8, 0.2
    wn = 2 * math.pi * f / math.sqrt(1 - zeta ** 2)
    y = 0.03 * np.exp(-zeta * wn * t) * np.cos(2 * math.pi * f * t + 0.4)
    fi, zi = pair_damping(t, y, 0.5)
    assert abs(fi - f) < 1e-6 and abs(zi - zeta) < 1e-6
    # with white noise of a tenth of the signal's RMS on it: within 0.01
    noisy = y + 0.1 * np.sqrt(np.mean(y[t >= 0.5] ** 2)) * np.random.default_rng(4).standard_normal(t.size)
    fi, zi = pair_damping(t, noisy, 0.5)
    assert abs(fi - f) < 0.01 and abs(zi - zeta) < 0.01


def test_step_cost_of_a_run_is_the_design_cost_of_its_initial_deviation():
    """The linear deviation loop z~' = A_cl z~ from z~(0) = -z_ss (a unit front step) has the cost
    s' P s, P the closed loop's Lyapunov solution: the rank-one part of the design's trace(P X0)."""
    d = h.design(P0, U, "full")
    prob = d._problem
    K = d.K_dev.reshape(1, 6)
    Acl = prob.Az - prob.Bu @ K
    P = scipy.linalg.solve_continuous_lyapunov(Acl.T, -(prob.Qz + prob.rho * K.T @ K))
    s = -prob.zss
    dt = 1e-3
    t = np.arange(0.0, 30.0, dt)
    Phi = scipy.linalg.expm(Acl * dt)
    zt = np.empty((t.size, 6))
    zt[0] = s
    for k in range(1, t.size):
        zt[k] = Phi @ zt[k - 1]
    z = zt + prob.zss
    dr = prob.kss - zt @ d.K_dev
    J = step_cost_of_run(d, z[:, :4], z[:, 4:], dr, np.ones(t.size), dt)
    assert J == pytest.approx(float(s @ P @ s), rel=1e-4)


def test_a_failing_estimation_part_still_writes_the_report_then_fails(tmp_path, monkeypatch):
    ctl = types.ModuleType("hitchdyn._control_study")
    ctl.run = lambda p, out, progress: ([study.Finding("F10", "t", "p", {"x": 1.0}, True)], [])
    est = types.ModuleType("hitchdyn._estimation_study")

    def run(p, out, progress):
        raise RuntimeError("filter diverged")

    est.run = run
    monkeypatch.setitem(sys.modules, "hitchdyn._control_study", ctl)
    monkeypatch.setitem(sys.modules, "hitchdyn._estimation_study", est)
    monkeypatch.setattr(study, "_fig2", lambda p, out: (study.Finding("F1", "t", "p", {"x": 1.0}, True),
                                                        study.Finding("F2", "t", "p", {"x": 1.0}, True), "f.png"))
    for name, fid in [("_fig3", "F3"), ("_fig4", "F4"), ("_fig5", "F5"), ("_fig67", "F6"), ("_fig8", "F7"),
                      ("_fig9", "F8"), ("_fig10", "F9")]:
        monkeypatch.setattr(study, name, lambda p, out, fid=fid: study.Finding(fid, "t", "p", {"x": 1.0}, True))
    monkeypatch.setattr(study, "_map", lambda p, out: "map.png")
    with pytest.raises(RuntimeError, match="filter diverged"):
        study.run(h.nominal(), tmp_path, progress=False)
    text = (tmp_path / "report.md").read_text()
    assert "the estimation part failed: RuntimeError: filter diverged" in text
    assert text.rstrip().splitlines()[-1] == "10 of 10 findings reproduced"


def test_f16_reports_the_measured_steer_loop_as_the_sampled_state_feedback_loop():
    from hitchdyn import _estimation_study as es

    f16 = es.finding16(P0, U)
    m = f16.measured
    # the measured-steer loop is the sampled state-feedback loop (see above), margin for margin
    for k in ("phase_deg", "delay_ms"):
        assert m[f"full_fb_hitch_sensors_lqg_measured_steer_{k}"] == pytest.approx(m[f"full_fb_sampled_{k}"], rel=1e-6)
    assert m["full_fb_continuous_phase_deg"] >= 60.0
    assert f16.id == "F16" and isinstance(f16.holds, bool) and f16.predicate and f16.note
