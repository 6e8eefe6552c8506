"""The nonlinear model's hitch force Fxh at a zero trailer steer takes sin(theta) for sin(theta + delta_t)
(one sine fewer). The shortcut must give the same bits as the formula for either zero of delta_t, the
sign of a zero result included: Fxh = -Fyt sin(theta + delta_t) - m2 a2 (r_dot + phi_dot) sin(theta),
evaluated here in the same order from the core's own Fyt and rates."""
import math

import numpy as np

import hitchdyn as hd


def _bits(v: float) -> int:
    return int(np.float64(v).view(np.int64))


def test_fxh_at_either_zero_steer_matches_the_formula_bit_for_bit():
    p = hd.nominal()
    u = 25.0
    checked = 0
    for th in (0.0, -0.0, 1e-300, -1e-300, 0.2, -0.35):
        for dt in (0.0, -0.0):
            for v, r, ph in ((-1.0, -0.5, 1.0), (0.0, 0.0, 0.0), (0.3, 0.1, -0.2), (-0.0, -0.0, -0.0)):
                x = [v, r, ph, th]
                d = [0.0, 0.0, dt]
                f = hd.forces(p, u, x, d)
                xd = hd.derivatives(p, u, x, d)
                want = -f["Fyt"] * math.sin(th + dt) - p.m2 * p.a2 * (xd[1] + xd[2]) * math.sin(th)
                assert _bits(f["Fxh"]) == _bits(want), (x, d, f["Fxh"], want)
                checked += 1
    assert checked == 48
