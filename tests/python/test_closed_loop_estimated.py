"""The closed loop on measurements (plant -> sensors -> estimator -> controller -> actuator, in C++)
against the closed loop on the true state."""

import numpy as np
import pytest

import hitchdyn as h
from hitchdyn.estimation import (SENSOR_NAMES, Estimator, ProcessNoise, Sensors, default_sensors, design_schedule,
                                 simulate_closed_loop_estimated)

P0 = h.nominal()
U = 120 / 3.6
SP = np.array([0.9, 1.0, 1.1]) * U


@pytest.fixture(scope="module")
def setup():
    gains = h.design_schedule(P0, SP, "full")
    sens_set = default_sensors(hitch_angle=True)
    est = Estimator(design_schedule(P0, SP, sens_set, ProcessNoise(200.0, 150.0, 20.0), ("gyro_bias", "acc_bias")))
    return gains, sens_set, est


def test_loop_on_measurements_follows_the_loop_on_the_state(setup):
    gains, sens_set, est = setup
    t = np.arange(0, 4.0, 1e-3)
    df = np.where(t >= 0.2, 0.01, 0.0)
    r = simulate_closed_loop_estimated(P0, U, gains, Sensors(sens_set, seed=3), est, t, df)
    assert r.plant_status == h.Status.Ok and r.x.shape == (t.size, 4) and r.x_hat.shape == (t.size, 4)
    assert r.y.shape == (t.size, len(SENSOR_NAMES)) and np.all(np.isfinite(r.x_hat))
    ref = h.simulate_closed_loop(P0, U, gains.controller(P0), t, df)
    # The estimation error e = x_hat - x enters the plant through the full-state gain as the rear
    # steer -K_x e. With the filter's steady sigmas s_i, a steady error moves the hitch angle by at most
    # sum_i 3 s_i |K_x,i g_theta|, g = A_cl^-1 B_r the linear closed loop's response to a constant rear
    # steer (the triangle bound on 3 sigma per state), which bounds the last second's mean offset.
    sd = est.schedule.designs[1].steady_std
    Kx, _, _ = gains.gains(U)
    A, B = h.linear_model(P0, U)
    g = np.linalg.solve(A - np.outer(B[:, 1], Kx), B[:, 1])
    bound = float(np.sum(3 * sd[:4] * np.abs(Kx * g[3])))
    offset = abs(np.mean(r.x[-1000:, 3]) - np.mean(ref.x[-1000:, 3]))
    assert offset <= bound, (offset, bound)
    # the estimate follows the state: yaw rate and sideslip velocity within 5 of the filter's steady
    # sigmas, the hitch angle within one step of the hitch sensor's quantizer (0.088 deg: the
    # quantization, not averaged away on a slow signal, bounds it)
    assert np.max(np.abs(r.x_hat[500:, 0] - r.x[500:, 0])) < 5 * sd[0]
    assert np.max(np.abs(r.x_hat[500:, 1] - r.x[500:, 1])) < 5 * sd[1]
    assert np.max(np.abs(r.x_hat[500:, 3] - r.x[500:, 3])) < sens_set.specs["hitch_angle"].quantum
    ok = (r.estimator_status == int(h.Status.Ok)) | (r.estimator_status == int(h.Status.MeasurementRejected))
    assert np.all(ok)


def test_same_seed_same_run_and_the_objects_are_not_advanced(setup):
    gains, sens_set, est = setup
    t = np.arange(0, 0.5, 1e-3)
    df = np.full(t.size, 0.01)
    s = Sensors(sens_set, seed=11)
    a = simulate_closed_loop_estimated(P0, U, gains, s, est, t, df)
    b = simulate_closed_loop_estimated(P0, U, gains, s, est, t, df)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.y, b.y)
    assert np.all(est.state == 0)


def test_refusals(setup):
    gains, sens_set, est = setup
    t = np.arange(0, 0.1, 1e-3)
    df = np.zeros(t.size)
    with pytest.raises(ValueError, match="estimator measures hitch_angle"):
        simulate_closed_loop_estimated(P0, U, gains, Sensors(default_sensors(), seed=0), est, t, df)
    with pytest.raises(ValueError, match="whole multiple of dt"):
        simulate_closed_loop_estimated(P0, U, gains, Sensors(sens_set), est, np.arange(0, 0.1, 3e-3), np.zeros(34))
    with pytest.raises(ValueError, match="delta_f must have"):
        simulate_closed_loop_estimated(P0, U, gains, Sensors(sens_set), est, t, df[:-1])


def test_a_jackknife_ends_with_the_crossing_row_of_the_loop_on_the_state():
    # A trailer with its CG far forward diverges above 16.85 m/s: an RK4 stage passes the model's
    # hitch-angle limit inside the last step. With a controller that commands nothing the plant is the
    # same in both loops, whatever the sensors and the estimate: the same rows and the same crossing
    # row, at the limit, at t_stop inside the last step.
    q = P0.replace(b2=0.97 * P0.l2, a2=0.03 * P0.l2)
    u, dt = 1.2 * 16.85, 0.01
    idle = h.control.GainSchedule(speeds=np.array([10.0, 30.0]), Kx=np.zeros((2, 4)), Kref=np.zeros((2, 2)),
                                  Kff=np.zeros(2), scheme="full", designs=())
    sens_set = default_sensors(hitch_angle=True)
    for c in SENSOR_NAMES:
        sens_set = sens_set.with_channel(c, rate=1.0 / dt)
    est = Estimator(design_schedule(q, [15.0, 25.0], sens_set, ProcessNoise(200.0, 150.0, 20.0), Ts=dt))
    t = np.arange(0.0, 15.0, dt)
    x0 = [0.01, 0.01, 0.0, 0.01]
    r = simulate_closed_loop_estimated(q, u, idle, Sensors(sens_set, Ts=dt, seed=5), est, t, np.zeros(t.size), x0=x0,
                                       model="exact")
    ref = h.control.simulate_closed_loop(q, u, idle.controller(q, Ts=dt), t, np.zeros(t.size), x0=x0, model="exact")
    assert ref.plant_status == h.Status.HitchAngleLimit and ref.crossing_row
    assert r.plant_status == h.Status.HitchAngleLimit and r.crossing_row
    k = r.t.size
    assert abs(r.x[-1, 3]) == pytest.approx(h.MAX_HITCH_ANGLE, abs=1e-9)
    assert t[k - 2] < r.t[-1] == r.t_stop < t[k - 1]
    np.testing.assert_array_equal(r.t, ref.t)
    np.testing.assert_array_equal(r.x, ref.x)
    np.testing.assert_array_equal(r.delta_r_applied, ref.delta_r_applied)
    assert r.x_hat.shape == (k, 4) and r.y.shape == (k, len(SENSOR_NAMES)) and r.estimator_status.shape == (k,)
