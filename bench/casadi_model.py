"""The paper's nonlinear model (A1) written in CasADi symbolics: a peer for the benchmarks.

The model is written here from docs/model.md section 5, independently of the C++ code:
M(theta) q' = K(theta, u) q / u + E(theta) w, q = [v, r, phi], w = [delta_f, delta_r,
delta_t + tan(theta)], theta' = phi, solved for q' symbolically. The parameters and the speed are
numbers when the expressions are built, so CasADi folds them into constants (hitchdyn computes the
same speed-only coefficients once, at init()).

    python bench/casadi_model.py --check            compare with hitchdyn.derivatives (exit 1 on mismatch)
    python bench/casadi_model.py --generate DIR     write DIR/hd_casadi_o2.c, hd_casadi_o3.c (+ .h)

The generated C has, per file, three functions (prefix hdc_o2_ or hdc_o3_, one file per
optimization level so both link into one binary): <prefix>f (x, delta) -> x_dot,
<prefix>rk4 (x, delta, h) -> x after one classical RK4 step of length h, and <prefix>jacobians
(x, delta) -> (d x_dot / d x, d x_dot / d delta), the Jacobians of the derivatives (not of the
step), by CasADi's algorithmic differentiation, dense and column-major. No checks of the point are
generated (hitchdyn's kernels check theirs).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import casadi as ca
import numpy as np

U = 25.0  # the benchmarks' forward speed [m/s]
TOL = 1e-12  # agreement with hitchdyn.derivatives, relative to max(1, |x_dot|)


def derivatives_expr(p, u, x, d):
    """x_dot of (A1) as CasADi expressions of x (4) and d (3); p a mapping of the 12 parameters
    (SI units), u the forward speed [m/s]."""
    m1, Iz1, a1, b1, c = p["m1"], p["Iz1"], p["a1"], p["b1"], p["c"]
    m2, Iz2, a2, b2 = p["m2"], p["Iz2"], p["a2"], p["b2"]
    Cf, Cr, Ct = p["Cf"], p["Cr"], p["Ct"]
    l2 = a2 + b2
    v, r, ph, th = x[0], x[1], x[2], x[3]
    C, S = ca.cos(th), ca.sin(th)
    M = ca.vertcat(
        ca.horzcat(m1 + m2, -m2 * (c + a2 * C), -m2 * a2 * C),
        ca.horzcat(m1 * c, Iz1, 0),
        ca.horzcat(-m2 * a2 * C, Iz2 + m2 * a2**2 + m2 * c * a2 * C, Iz2 + m2 * a2**2),
    )
    K = ca.vertcat(
        ca.horzcat(-(Cf + Cr + Ct * C), -a1 * Cf + b1 * Cr + (c * C + l2) * Ct - (m1 + m2) * u**2, l2 * Ct),
        ca.horzcat(-(a1 + c) * Cf + (b1 - c) * Cr, -a1 * (a1 + c) * Cf + b1 * (c - b1) * Cr - m1 * c * u**2, 0),
        ca.horzcat(l2 * Ct, -l2 * (c * C + l2) * Ct / C + m2 * a2 * u**2 * C, -l2**2 * Ct / C),
    )
    E = ca.vertcat(
        ca.horzcat(Cf, Cr, Ct * C),
        ca.horzcat((a1 + c) * Cf, (c - b1) * Cr, 0),
        ca.horzcat(0, 0, -l2 * Ct),
    )
    w = ca.vertcat(d[0], d[1], d[2] + S / C)
    q = ca.vertcat(v, r, ph)
    qd = ca.solve(M, K @ q / u + E @ w)  # a 3x3 symbolic solve: what a CasADi user writes
    return ca.vertcat(qd, ph)


def functions(p, u=U):
    """CasADi Functions f(x, delta), rk4(x, delta, h) and jac(x, delta) (SX: scalar expression graphs)."""
    x = ca.SX.sym("x", 4)
    d = ca.SX.sym("delta", 3)
    h = ca.SX.sym("h")
    xdot = derivatives_expr(p, u, x, d)
    f = ca.Function("f", [x, d], [xdot], ["x", "delta"], ["xdot"])
    k1 = f(x, d)
    k2 = f(x + h / 2 * k1, d)
    k3 = f(x + h / 2 * k2, d)
    k4 = f(x + h * k3, d)
    rk4 = ca.Function("rk4", [x, d, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)], ["x", "delta", "h"], ["xnext"])
    jac = ca.Function("jacobians", [x, d], [ca.densify(ca.jacobian(xdot, x)), ca.densify(ca.jacobian(xdot, d))],
                      ["x", "delta"], ["Jx", "Jd"])
    return f, rk4, jac


def random_points(n, seed=1):
    """n states and inputs spread over the model's range (|theta| up to 1.2 rad, steers up to 0.3 rad)."""
    rng = np.random.default_rng(seed)
    xs = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-1, 1, n), rng.uniform(-1.5, 1.5, n),
                          rng.uniform(-1.2, 1.2, n)])
    ds = rng.uniform(-0.3, 0.3, (n, 3))
    return xs, ds


def check(n=20, u=U, seed=1):
    """Largest error of CasADi's x_dot against hitchdyn.derivatives, relative to max(1, |x_dot|), at n
    random points, and of CasADi's Jacobians against hitchdyn.jacobians (same scaling)."""
    import hitchdyn

    p = hitchdyn.nominal()
    f, _, jac = functions(p.to_dict(), u)
    worst_f = worst_j = 0.0
    for x, d in zip(*random_points(n, seed)):
        ref = hitchdyn.derivatives(p, u, x, d)
        got = np.asarray(f(x, d)).ravel()
        worst_f = max(worst_f, float(np.max(np.abs(got - ref)) / max(1.0, float(np.max(np.abs(ref))))))
        Jx, Jd = hitchdyn.linearize(p, u, x, d)
        gx, gd = (np.asarray(m) for m in jac(x, d))
        for a, b in ((gx, Jx), (gd, Jd)):
            worst_j = max(worst_j, float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b))))))
    return worst_f, worst_j


def generate(outdir, u=U):
    """Write the C of f, rk4 and jac twice (prefixes hdc_o2_ and hdc_o3_) into outdir."""
    import hitchdyn

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    p = hitchdyn.nominal().to_dict()
    for level in ("o2", "o3"):
        name = f"hd_casadi_{level}"
        cg = ca.CodeGenerator(name + ".c", {"with_header": True})
        for fn in functions(p, u):
            # the same expression graph under a name of this file's own, so both files link together
            ins = fn.sx_in()
            cg.add(ca.Function(f"hdc_{level}_{fn.name()}", ins, fn.call(ins, True, False), fn.name_in(), fn.name_out()))
        cg.generate(str(out) + "/")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with hitchdyn; exit 1 on a mismatch above 1e-12 (relative)")
    ap.add_argument("--generate", metavar="DIR", help="write the generated C into DIR")
    a = ap.parse_args(argv)
    status = 0
    if a.check:
        ef, ej = check()
        ok = ef <= TOL and ej <= TOL
        print(f"CASADI check: x_dot max rel error {ef:.2e} (bound {TOL:.0e}), Jacobians {ej:.2e} (bound {TOL:.0e}): "
              f"{'ok' if ok else 'MISMATCH'}")
        status = 0 if ok else 1
    if a.generate:
        print(f"CASADI generated {generate(a.generate)}/hd_casadi_o2.c, hd_casadi_o3.c")
    return status


if __name__ == "__main__":
    sys.exit(main())
