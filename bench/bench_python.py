"""Python benchmarks of hitchdyn beside what a user would otherwise write, in the same run.

Every comparison runs the same model with the same parameters (``hitchdyn.nominal()``, passed as a
dict to the independent numpy reference in tests/reference/model.py) at the same speed. Printed:
one line per measurement, the ratios, and a last line ``JSON {...}`` with all numbers for
bench/run_all.py. Timings are wall-clock (time.perf_counter); each fast case is repeated and the
median of the repeats is reported.

Every peer (numpy, scipy, python-control) runs with its BLAS/LAPACK and OpenMP pools pinned to one
thread (threadpoolctl, from the ``bench`` extra), as hitchdyn's calls are single-threaded; only the
last case, 1000 simulations on two Python threads, uses the second core on purpose.

Usage: python bench/bench_python.py [--quick]
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
# every peer imported before the thread pools are pinned: threadpoolctl limits the libraries loaded
import control
import scipy.integrate  # solve_ivp below; imported here so that its BLAS is pinned too
import scipy.linalg
from threadpoolctl import threadpool_info, threadpool_limits

import hitchdyn
from hitchdyn import _core

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "reference"))
import model as ref  # noqa: E402  (the independent numpy/sympy reference)

QUICK = "--quick" in sys.argv
U = 25.0  # forward speed [m/s]
DT = 1e-3
N = 10001  # 10 s at 1 ms
RESULTS: dict = {}


def casadi_version():
    try:
        import casadi
    except ImportError:
        return "absent"
    return casadi.__version__


def timed(f, repeat=7, number=1):
    """Median seconds per call of f() over `repeat` runs of `number` calls (after one warm-up)."""
    f()
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            f()
        runs.append((time.perf_counter() - t0) / number)
    return statistics.median(runs)


def put(name, seconds, note=""):
    RESULTS[name] = seconds
    if seconds < 1e-3:
        s = f"{seconds * 1e6:10.2f} us"
    else:
        s = f"{seconds * 1e3:10.3f} ms"
    print(f"PY   {name:40s} {s}  {note}", flush=True)


def ratio(name, slow, fast):
    r = RESULTS[slow] / RESULTS[fast]
    RESULTS[name] = r
    print(f"RATIO {name:39s} {r:10.1f}x  ({slow} / {fast})", flush=True)


def main():
    p = hitchdyn.nominal()
    pd = p.to_dict()
    t = np.arange(N) * DT
    steer = np.array([0.02, 0.0, 0.0])  # a 0.02 rad front-steer step from rest, held over the run
    delta = np.tile(steer, (N, 1))
    x0 = np.zeros(4)

    # ---- 10 s at 1 ms: numpy RK4 loop vs hitchdyn.simulate vs solve_ivp ----------------------------
    t0 = time.perf_counter()
    X_ref = ref.rk4_simulate(pd, U, x0, t if not QUICK else t[:1001], delta if not QUICK else delta[:1001], "nonlinear")
    el = time.perf_counter() - t0
    if QUICK:
        el *= 10.0  # 1 s measured, scaled to 10 s
    put("numpy_rk4_loop_10s", el, "(tests/reference rk4_simulate, nonlinear)")

    put("hitchdyn_simulate_10s", timed(lambda: hitchdyn.simulate(p, U, x0, t, delta), repeat=15),
        "(nonlinear, pose + forces)")
    put("hitchdyn_simulate_10s_noforces", timed(lambda: hitchdyn.simulate(p, U, x0, t, delta, forces=False), repeat=15))
    r = hitchdyn.simulate(p, U, x0, t, delta, forces=False)
    m = min(len(X_ref), len(r.x))
    print(f"     max |x_hitchdyn - x_numpy| = {np.max(np.abs(r.x[:m] - X_ref[:m])):.2e} (same RK4, same model)")
    ratio("speedup_vs_numpy_loop", "numpy_rk4_loop_10s", "hitchdyn_simulate_10s")

    from scipy.integrate import solve_ivp

    def rhs(_t, x):
        return ref.derivatives(pd, U, x, steer)

    t_end = 10.0 if not QUICK else 1.0
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, t_end), x0, method="RK45", rtol=1e-8, atol=1e-10, t_eval=t[t <= t_end])
    el = time.perf_counter() - t0
    if QUICK:
        el *= 10.0
    put("solve_ivp_rk45_10s", el, f"(rtol 1e-8, atol 1e-10, {sol.nfev} evaluations, status {sol.status})")
    ratio("speedup_vs_solve_ivp", "solve_ivp_rk45_10s", "hitchdyn_simulate_10s")

    # ---- CasADi (bench/casadi_model.py, the same model (A1) in CasADi symbolics) -------------------
    try:
        import casadi as ca
    except ImportError:
        ca = None
        print("NOTE casadi not installed (pip install hitchdyn[bench]): CasADi not compared", flush=True)
    if ca is not None:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import casadi_model

        _, rk4, _ = casadi_model.functions(pd, U)
        sim_plain = rk4.mapaccum("sim", N - 1)
        xs_ca = np.asarray(sim_plain(x0, steer, DT))
        print(f"     max |x_hitchdyn - x_casadi mapaccum| = {np.max(np.abs(r.x[1:].T - xs_ca)):.2e} (same RK4, same model)")
        put("casadi_mapaccum_rk4_10s", timed(lambda: sim_plain(x0, steer, DT), repeat=5 if not QUICK else 2),
            "(CasADi mapaccum of the RK4 step, its virtual machine)")
        try:
            t0 = time.perf_counter()
            ins = rk4.mx_in()
            sim_jit = ca.Function("sim_jit", ins, [sim_plain(*ins)],
                                  {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O3"], "verbose": False}})
            sim_jit(x0, steer, DT)
            jit_s = time.perf_counter() - t0
            put("casadi_mapaccum_rk4_10s_jit", timed(lambda: sim_jit(x0, steer, DT), repeat=15 if not QUICK else 3),
                f"(the same, JIT-compiled C at -O3; compiling took {jit_s:.1f} s, not counted)")
            ratio("speedup_vs_casadi_mapaccum_jit", "casadi_mapaccum_rk4_10s_jit", "hitchdyn_simulate_10s_noforces")
        except RuntimeError as e:  # no C compiler for the JIT
            print(f"NOTE CasADi JIT unavailable ({str(e).splitlines()[0][:80]}): only the plain mapaccum timed")
        ratio("speedup_vs_casadi_mapaccum", "casadi_mapaccum_rk4_10s", "hitchdyn_simulate_10s_noforces")
        xs_, ds_ = ca.SX.sym("x", 4), ca.SX.sym("d", 3)
        t_end_c = 10.0 if not QUICK else 1.0
        grid = t[1:][t[1:] <= t_end_c + 1e-12]
        integ = ca.integrator("cv", "cvodes", {"x": xs_, "p": ds_, "ode": casadi_model.derivatives_expr(pd, U, xs_, ds_)},
                              0.0, grid, {"reltol": 1e-8, "abstol": 1e-10})
        xc = np.asarray(integ(x0=x0, p=steer)["xf"])
        m_c = xc.shape[1]
        print(f"     max |x_hitchdyn - x_cvodes| = {np.max(np.abs(r.x[1:m_c + 1].T - xc)):.2e} (RK4 at 1 ms vs CVODES rtol 1e-8)")
        el = timed(lambda: integ(x0=x0, p=steer), repeat=3 if not QUICK else 1)
        put("casadi_cvodes_10s", el * (10.0 / t_end_c), f"(CVODES rtol 1e-8, atol 1e-10, {len(grid)} output times"
            f"{', 1 s measured, scaled to 10 s' if QUICK else ''})")
        ratio("speedup_vs_casadi_cvodes", "casadi_cvodes_10s", "hitchdyn_simulate_10s_noforces")

    # ---- per-call binding overhead -----------------------------------------------------------------
    x1 = np.array([0.1, 0.05, -0.02, 0.03])
    put("hitchdyn_derivatives_call", timed(lambda: hitchdyn.derivatives(p, U, x1, steer), repeat=7, number=2000),
        "(public API: Params -> ParamsData, checks)")
    pdata = hitchdyn._model._params(p)
    put("core_derivatives_call", timed(lambda: _core.derivatives(pdata, U, x1, steer, "nonlinear"), repeat=7, number=2000),
        "(_core directly, ParamsData prepared)")
    put("numpy_reference_derivatives", timed(lambda: ref.derivatives(pd, U, x1, steer), repeat=7, number=2000))
    put("hitchdyn_simulate_2_samples", timed(lambda: hitchdyn.simulate(p, U, x0, t[:2], delta[:2]), repeat=7, number=500),
        "(fixed cost of one simulate call)")

    # ---- step response of the linear model ----------------------------------------------------------
    A, B = hitchdyn.linear_model(p, U)
    C = np.eye(4)
    sys_f = control.ss(A, B[:, [0]], C, np.zeros((4, 1)))
    put("control_step_response_10s", timed(lambda: control.step_response(sys_f, T=t), repeat=5),
        "(python-control, 10001 samples)")
    put("hitchdyn_simulate_linear_10s",
        timed(lambda: hitchdyn.simulate(p, U, x0, t, np.array([1.0, 0.0, 0.0]), model="linear", forces=False), repeat=15),
        "(unit front-steer step, RK4)")
    ratio("speedup_vs_control_step_response", "control_step_response_10s", "hitchdyn_simulate_linear_10s")
    put("hitchdyn_analysis_step_response_1k", timed(lambda: hitchdyn.step_response(p, U, t[:1001], model="linear"), repeat=3),
        "(hitchdyn.analysis.step_response, exact expm per sample, 1001 samples)")

    # ---- Riccati (6-state design: the car-trailer model + 2-state reference vehicle, rear steer) -----
    Ab, Bb = hitchdyn.bicycle_model(p, U)
    A6 = np.zeros((6, 6))
    A6[:4, :4] = A
    A6[4:, 4:] = Ab
    B6 = np.zeros((6, 1))
    B6[:4, 0] = B[:, 1]
    Q6 = np.eye(6)
    Q6[3, 3] = 10.0
    R1 = np.eye(1)
    put("scipy_solve_continuous_are_6", timed(lambda: scipy.linalg.solve_continuous_are(A6, B6, Q6, R1), repeat=7, number=50))
    put("control_lqr_6", timed(lambda: control.lqr(A6, B6, Q6, R1), repeat=7, number=50))
    lqr = getattr(hitchdyn, "lqr", None)
    care = getattr(_core, "care", None)
    if lqr is not None:
        put("hitchdyn_lqr_6", timed(lambda: lqr(A6, B6, Q6, R1), repeat=7, number=50), "(hitchdyn.lqr)")
        hd = "hitchdyn_lqr_6"
    elif care is not None:
        put("hitchdyn_lqr_6", timed(lambda: care(A6, B6, Q6, R1), repeat=7, number=50),
            "(hitchdyn._core.care; no public hitchdyn.lqr yet)")
        hd = "hitchdyn_lqr_6"
    else:
        print("NOTE hitchdyn has no lqr/care binding in this build: Riccati not compared")
        hd = None
    if hd is not None:
        X_s = scipy.linalg.solve_continuous_are(A6, B6, Q6, R1)
        out = lqr(A6, B6, Q6, R1) if lqr is not None else care(A6, B6, Q6, R1)
        Xh = out["X"] if isinstance(out, dict) else out[1] if lqr is not None else out[0]
        try:
            print(f"     max |X_hitchdyn - X_scipy| / max |X| = {np.max(np.abs(np.asarray(Xh) - X_s)) / np.max(np.abs(X_s)):.1e}")
        except Exception as e:  # the binding's return layout may change while it is in progress
            print(f"     (could not compare X: {e})")
        ratio("speedup_vs_scipy_care", "scipy_solve_continuous_are_6", hd)
        ratio("speedup_vs_control_lqr", "control_lqr_6", hd)

    # ---- eigen sweep of 100 000 speeds --------------------------------------------------------------
    n_sweep = 100_000 if not QUICK else 10_000
    speeds = np.linspace(1.0, 60.0, n_sweep)
    put("hitchdyn_sweep_100k", timed(lambda: hitchdyn.sweep(p, "u", speeds), repeat=3),
        f"(modal analysis + tracking, {n_sweep} points)")
    put("hitchdyn_sweep_100k_notracking", timed(lambda: hitchdyn.sweep(p, "u", speeds, tracking=False), repeat=3))
    t0 = time.perf_counter()
    As = np.stack([hitchdyn.linear_model(p, float(s))[0] for s in speeds])
    put("build_A_stack_python_loop_100k", time.perf_counter() - t0, "(hitchdyn.linear_model per speed, for numpy)")
    put("numpy_eigvals_batched_100k", timed(lambda: np.linalg.eigvals(As), repeat=3), "(eigenvalues only, (n,4,4) stack)")
    put("numpy_eig_batched_100k", timed(lambda: np.linalg.eig(As), repeat=3), "(with eigenvectors)")
    ratio("sweep_vs_numpy_eigvals", "numpy_eigvals_batched_100k", "hitchdyn_sweep_100k")
    if QUICK:
        for k in ("hitchdyn_sweep_100k", "numpy_eigvals_batched_100k"):
            RESULTS[k] *= 100_000 / n_sweep

    # ---- 1000 simulations of 10 s, serial vs 2 threads (GIL released in simulate) --------------------
    n_sims = 1000 if not QUICK else 50
    steers = [np.array([0.02 * (1 + (k % 7) / 7), 0.0, 0.0]) for k in range(n_sims)]

    def one(k):
        return hitchdyn.simulate(p, U, x0, t, steers[k], forces=False).status

    t0 = time.perf_counter()
    for k in range(n_sims):
        one(k)
    put("sims_1000_serial", time.perf_counter() - t0, f"({n_sims} x 10 s)")
    with ThreadPoolExecutor(2) as ex:
        list(ex.map(one, range(4)))
        t0 = time.perf_counter()
        list(ex.map(one, range(n_sims)))
        put("sims_1000_threads2", time.perf_counter() - t0, "(ThreadPoolExecutor(2))")
    ratio("threads2_speedup", "sims_1000_serial", "sims_1000_threads2")
    if QUICK:
        for k in ("sims_1000_serial", "sims_1000_threads2"):
            RESULTS[k] *= 1000 / n_sims

    RESULTS["versions"] = {"python": sys.version.split()[0], "numpy": np.__version__,
                           "scipy": __import__("scipy").__version__, "control": control.__version__,
                           "hitchdyn": hitchdyn.__version__,
                           "casadi": casadi_version(),
                           "thread_pools": ", ".join(f"{d.get('internal_api')} {d.get('num_threads')}"
                                                     for d in threadpool_info())}
    print("JSON " + json.dumps(RESULTS), flush=True)


if __name__ == "__main__":
    with threadpool_limits(limits=1):
        pools = [f"{d.get('internal_api')} {d.get('num_threads')}" for d in threadpool_info()]
        print("NOTE thread pools (library, threads): " + (", ".join(pools) or "none loaded yet"), flush=True)
        main()
