"""Example 01 (twin of cpp/examples/01_lane_change.cpp): a single-sine lane change at 80 km/h with
the paper's nonlinear model, RK4 at 1 ms, with the ground paths of car and trailer."""

import numpy as np

import hitchdyn as hd

p = hd.nominal()
u = hd.kph(80.0)  # [m/s]
t = np.arange(0.0, 8.0 + 1e-9, 1e-3)  # [s]
amp, f = hd.deg(1.5), 0.5  # steer amplitude [rad], frequency [Hz]
delta = np.zeros((t.size, 3))
delta[:, 0] = np.where(t < 1.0 / f, amp * np.sin(2 * np.pi * f * t), 0.0)

res = hd.simulate(p, u, np.zeros(4), t, delta)
if not res.ok:
    raise SystemExit(f"stopped at t = {res.t_stop:.3f} s: {res.status}")
theta_max = np.abs(res.state("theta")).max()
print(f"lane change at {u * 3.6:.0f} km/h: peak |hitch angle| {np.degrees(theta_max):.2f} deg, "
      f"lateral offset after 8 s {res.pose[-1, 1]:.2f} m (trailer {res.trailer_pose[-1, 1]:.2f} m)")
