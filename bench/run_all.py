"""One command for all benchmarks: build the C++ benchmarks, run both builds and the Python
benchmarks, print one table of target / measured / ratio and the arithmetic-limit analysis.

    python bench/run_all.py [--quick] [--no-build] [--jobs N]

Run from anywhere; the build goes to build-bench/ at the top of the repository.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build-bench"

FLOPS_PER_CYCLE = 4.0  # scalar-ish double: 2 FMA ports x 1 lane x 2 flops


def sh(cmd, **kw):
    print("+ " + " ".join(str(c) for c in cmd), file=sys.stderr, flush=True)
    return subprocess.run(cmd, check=True, **kw)


def build(jobs):
    sh(["cmake", "-S", str(ROOT), "-B", str(BUILD), "-DHITCHDYN_BUILD_BENCH=ON", "-DHITCHDYN_BUILD_TESTS=OFF",
        "-DHITCHDYN_BUILD_EXAMPLES=OFF", "-DHITCHDYN_INSTALL=OFF", "-DCMAKE_BUILD_TYPE=Release",
        f"-DPython_EXECUTABLE={sys.executable}"], stdout=subprocess.DEVNULL)
    sh(["cmake", "--build", str(BUILD), "-j", str(jobs), "--target", "bench_core", "bench_count", "bench_core_native"])


def run_cpp(exe, quick):
    args = [str(BUILD / "bench" / exe)] + (["--quick"] if quick else [])
    out = sh(args, stdout=subprocess.PIPE, text=True).stdout
    sys.stderr.write(out)
    res = {"bench": {}, "count": {}, "sizeof": {}, "notes": [], "ghz": 0.0}
    for line in out.splitlines():
        f = line.split()
        if not f:
            continue
        if f[0] == "BENCH":
            res["bench"][f[1]] = {"mean": float(f[3]), "median": float(f[6]), "p99": float(f[8]), "worst": float(f[10])}
        elif f[0] == "COUNT":
            d = {"flops": int(f[3])}
            for k, v in re.findall(r"(\w+) +(\d+)", " ".join(f[4:])):
                d[k] = int(v)
            res["count"][f[1]] = d
        elif f[0] == "SIZEOF":
            res["sizeof"][f[1]] = int(f[2])
        elif f[0] == "CLOCK":
            res["ghz"] = float(f[1])
        elif f[0] == "NOTE":
            res["notes"].append(" ".join(f[1:]))
    return res


def run_python(quick):
    out = sh([sys.executable, str(ROOT / "bench" / "bench_python.py")] + (["--quick"] if quick else []),
             stdout=subprocess.PIPE, text=True).stdout
    sys.stderr.write(out)
    for line in out.splitlines():
        if line.startswith("JSON "):
            return json.loads(line[5:])
    raise RuntimeError("bench_python.py printed no JSON line")


def fmt_ns(ns):
    if ns is None:
        return "-"
    if ns < 1e3:
        return f"{ns:.0f} ns"
    if ns < 1e6:
        return f"{ns / 1e3:.1f} us"
    if ns < 1e9:
        return f"{ns / 1e6:.2f} ms"
    return f"{ns / 1e9:.2f} s"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="few repeats: a smoke test, not a measurement")
    ap.add_argument("--quick-python", action="store_true", help="full C++ runs, the Python part in quick mode")
    ap.add_argument("--no-build", action="store_true")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    if not a.no_build:
        build(a.jobs)
    cnt = run_cpp("bench_count", a.quick)
    port = run_cpp("bench_core", a.quick)
    port["count"].update(cnt["count"])
    port["notes"] += cnt["notes"]
    nat = run_cpp("bench_core_native", a.quick)
    py = run_python(a.quick or a.quick_python)
    ghz = port["ghz"] or 2.0
    load = os.getloadavg()

    print()
    print(f"hitchdyn benchmarks  ({platform.processor() or platform.machine()}, clock {ghz:.2f} GHz measured, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")
    print()
    print("Targets (reported, never asserted)")
    print(f"  {'target':58s} {'goal':>12s} {'measured':>12s} {'ratio':>8s}  status")
    P, N = port["bench"], nat["bench"]

    def row(name, goal_txt, measured_txt, ratio, ok):
        st = "met" if ok else ("MISSED" if ok is not None else "n/a")
        r = "-" if ratio is None else f"{ratio:.2f}"
        print(f"  {name:58s} {goal_txt:>12s} {measured_txt:>12s} {r:>8s}  {st}")

    def t_row(name, key, goal_ns, src=P):
        if key in src:
            m = src[key]["mean"]
            row(name, fmt_ns(goal_ns), fmt_ns(m), m / goal_ns, m <= goal_ns)
        else:
            row(name + " (not built yet)", fmt_ns(goal_ns), "-", None, None)

    t_row("nonlinear RK4 step, portable build (measured / goal)", "nonlinear_rk4_step", 150)
    t_row("controller tick, portable build", "controller_tick", 100)
    t_row("Riccati solve, 6-state design, portable build", "care_6state", 20000)
    for key, goal, what in (("speedup_vs_numpy_loop", 500, "10 s / 1 ms simulation: speed-up over the numpy RK4 loop"),
                            ("speedup_vs_solve_ivp", 50, "10 s / 1 ms simulation: speed-up over solve_ivp RK45")):
        v = py.get(key)
        row(what, f">= {goal}x", f"{v:.0f}x" if v else "-", (v / goal) if v else None, (v >= goal) if v else None)
    v = py.get("hitchdyn_sweep_100k")
    row("100 000-point eigen sweep (hitchdyn.sweep, from Python)", "< 0.3 s", f"{v:.3f} s" if v else "-",
        v / 0.3 if v else None, v < 0.3 if v else None)

    print()
    print("C++ kernels (per call; batch means: median / p99 / worst batch) and the arithmetic limit")
    print(f"  {'kernel':30s} {'portable':>10s} {'p99':>9s} {'worst':>9s} {'native':>10s} {'flops':>7s} {'div':>5s}"
          f" {'libm':>5s} {'limit':>8s} {'x limit':>8s}")
    for k, s in P.items():
        if k.startswith("libm") or k.startswith("fdiv"):
            continue
        c = port["count"].get(k)
        nv = N.get(k, {}).get("mean")
        if c:
            lim = c["flops"] / (FLOPS_PER_CYCLE * ghz)  # ns
            libm = c.get("trig", 0) + c.get("atan2", 0) + c.get("other", 0)
            lim_s, gap = f"{lim:.1f}", f"{s['mean'] / lim:.1f}" if lim > 0 else "-"
            fl, dv, lb = str(c["flops"]), str(c.get("div", "-")), str(libm)
        else:
            lim_s = gap = fl = dv = lb = "-"
        print(f"  {k:30s} {fmt_ns(s['mean']):>10s} {fmt_ns(s['p99']):>9s} {fmt_ns(s['worst']):>9s} {fmt_ns(nv):>10s}"
              f" {fl:>7s} {dv:>5s} {lb:>5s} {lim_s:>8s} {gap:>8s}")
    for k in ("libm_sin", "libm_atan2", "fdiv_chain"):
        if k in P:
            print(f"  {k:30s} {fmt_ns(P[k]['mean']):>10s}   (portable)   {fmt_ns(N.get(k, {}).get('mean')):>10s} (native)")
    print(f"  limit = flops / ({FLOPS_PER_CYCLE:.0f} flops/cycle x {ghz:.2f} GHz), arithmetic only (no libm, no division latency)")
    print()
    print("sizeof (bytes): " + ", ".join(f"{k} {v}" for k, v in port["sizeof"].items()))
    for n in port["notes"]:
        print("note: " + n)
    print()
    print("Python (same run)")
    for k, v in py.items():
        if k == "versions":
            continue
        if k.startswith(("speedup", "sweep_vs", "threads2")):
            print(f"  {k:44s} {v:10.1f}x")
        else:
            print(f"  {k:44s} {fmt_ns(v * 1e9):>10s}")
    print("  versions: " + ", ".join(f"{k} {v}" for k, v in py["versions"].items()))
    json.dump({"portable": port, "native": nat, "python": py, "load": load}, open(BUILD / "bench_results.json", "w"),
              indent=1)


if __name__ == "__main__":
    main()
