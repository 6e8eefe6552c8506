"""Example 04 (twin of cpp/examples/04_estimated_loop.cpp): example 02's 1 kHz loop on measurements.

The trailer of the preset ``rear_loaded`` (its CG behind the axle; it snakes above about 114 km/h)
swings at 120 km/h after the driver jerks the wheel (1 deg of front steer for 0.5 s).
The controller acts on the estimate of a steady-state Kalman filter instead of the true state: the
default sensors (gyro, accelerometer, rear-steer position, speed, front steer) plus the hitch-angle
sensor at 100 Hz feed the filter, which also estimates the gyro and accelerometer biases -- the
estimator that ``hitchdyn estimator --preset rear_loaded --hitch-angle --states gyro_bias,acc_bias``
writes as a C header for the C++ and C examples. The loop runs in C++
(``simulate_closed_loop_estimated``: plant -> sensors -> estimator -> controller -> actuator).
"""

import math

import numpy as np

import hitchdyn as h
from hitchdyn.estimation import (Estimator, ProcessNoise, Sensors, default_sensors, design_schedule,
                                 simulate_closed_loop_estimated)

p = h.presets()["rear_loaded"]
u = h.kph(120.0)
speeds = np.arange(60.0, 141.0, 10.0) / 3.6  # the C++ example's headers: 60..140 km/h
gains = h.design_schedule(p, speeds, "full")
sensor_set = default_sensors(hitch_angle=True)
# the filter, for the illustrative gust densities of docs/estimation.md
est = Estimator(design_schedule(p, speeds, sensor_set, ProcessNoise(200.0, 150.0, 20.0),
                                ("gyro_bias", "acc_bias")))
t = np.arange(0.0, 8.0, 1e-3)
delta_f = np.where((t >= 0.5) & (t < 1.0), math.radians(1.0), 0.0)  # the driver's front steer [rad]

# the ideal actuator, as the C++ example applies the command directly
res = simulate_closed_loop_estimated(p, u, gains, Sensors(sensor_set, Ts=1e-3, seed=1), est, t, delta_f,
                                     actuator=h.control.Actuator.ideal(), max_angle=math.radians(5.0), max_rate=0.5)
late = np.abs(res.x[t >= 6.0, 3]).max()
rms = np.sqrt(np.mean((res.x_hat[:, 3] - res.x[:, 3]) ** 2))
print(f"1 kHz loop on measurements at 120 km/h: |hitch angle| over the last 2 s <= {math.degrees(late):.2e} deg, "
      f"RMS hitch-angle estimation error {math.degrees(rms):.2e} deg, {res.warnings} warnings in {t.size} ticks")

# the same vehicle on the true state, for comparison
ctl = h.Controller(p, gains, Ts=1e-3, max_angle=math.radians(5.0), max_rate=0.5)
ref = h.simulate_closed_loop(p, u, ctl, t, delta_f, actuator=h.control.Actuator.ideal())
print(f"on the true state: |hitch angle| over the last 2 s <= {math.degrees(np.abs(ref.x[t >= 6.0, 3]).max()):.2e} deg")
ok = {int(h.Status.Ok), int(h.Status.MeasurementRejected)}
assert res.plant_status == h.Status.Ok and set(np.unique(res.estimator_status)) <= ok
assert late < 1e-3
