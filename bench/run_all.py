"""One command for all benchmarks: build the C++ benchmarks, run both builds and the Python
benchmarks, print one table of target / measured / ratio and the arithmetic-limit analysis.

    python bench/run_all.py [--quick] [--headline] [--no-build] [--jobs N]

Run from anywhere; the build goes to build-bench/ at the top of the repository. The 1-minute load
average is recorded before and after each group (the three C++ binaries, the Python part) into the
JSON and the printed table. --headline marks a run whose numbers are meant for bench/README.md: it
is refused (a message with the measured load, exit status 3) when any of those readings exceeds
HEADLINE_MAX_LOAD. Quick runs and CI runs (CI set in the environment) are never refused.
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

# Arithmetic limit of the portable build (x86-64 baseline, SSE2, no -march, so no FMA): the core
# (AMD Zen 3 here) has two floating-point multiply pipes and two add pipes; the kernels are scalar
# code, one double per operation, so at best 2 adds + 2 multiplies per cycle = 4 flops/cycle when
# adds and multiplies are balanced (packed SSE2, two doubles per register, would double it; FMA,
# which the portable build never emits, would not be counted anyway). See bench/README.md.
FLOPS_PER_CYCLE = 4.0

HEADLINE_MAX_LOAD = 1.5  # above this 1-minute load average, --headline runs are refused


def read_load(getloadavg=None):
    """The three load averages (1, 5, 15 min), rounded for the record."""
    return [round(float(v), 2) for v in (getloadavg or os.getloadavg)()]


def record_load(loads, group, when, getloadavg=None):
    """Put the load average `when` ('before' or 'after') group `group` into `loads` and return it."""
    v = read_load(getloadavg)
    loads.setdefault(group, {})[when] = v
    return v


def headline_refusal(loads, headline, quick, ci):
    """None when the run may stand as headline numbers (or is not meant as such); else the reason,
    naming the highest 1-minute load average seen and the bound. Quick and CI runs are never refused."""
    if not headline or quick or ci:
        return None
    worst = max((v[0] for g in loads.values() for v in g.values()), default=0.0)
    if worst > HEADLINE_MAX_LOAD:
        return (f"refused: load average {worst:.2f} (1 min, the highest reading), above {HEADLINE_MAX_LOAD}; "
                "these numbers are not for bench/README.md. Re-run on an idle machine.")
    return None


def load_text(entry):
    b, a = entry.get("before"), entry.get("after")
    f = (lambda v: "-" if v is None else f"{v[0]:.2f}")
    return f"load {f(b)} -> {f(a)}"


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
        elif f[0] == "TSC":
            res["tsc_ghz"] = float(f[1])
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


def casadi_cells(bench, kernel, level):
    """The CasADi column (its mean per call) and the ratio CasADi / hitchdyn of the interleaved pair
    for `kernel`, or '-' when the peer was not built or has no such kernel."""
    c, h = bench.get(f"casadi_{level}_{kernel}"), bench.get(f"pair_{level}_{kernel}")
    if not c or not h or h["mean"] <= 0:
        return "-", "-"
    return fmt_ns(c["mean"]), f"{c['mean'] / h['mean']:.2f}"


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
    ap.add_argument("--headline", action="store_true",
                    help=f"numbers for bench/README.md: refused above load average {HEADLINE_MAX_LOAD}")
    ap.add_argument("--no-build", action="store_true")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    ci = bool(os.environ.get("CI"))
    loads = {}
    record_load(loads, "start", "before")
    refusal = headline_refusal(loads, a.headline, a.quick, ci)
    if refusal is not None:  # do not spend minutes on numbers that would be refused
        print(refusal, file=sys.stderr)
        sys.exit(3)
    if not a.no_build:
        build(a.jobs)

    def group(name, f):
        record_load(loads, name, "before")
        r = f()
        record_load(loads, name, "after")
        return r

    cnt = group("bench_count", lambda: run_cpp("bench_count", a.quick))
    port = group("bench_core", lambda: run_cpp("bench_core", a.quick))
    port["count"].update(cnt["count"])
    port["notes"] += cnt["notes"]
    nat = group("bench_core_native", lambda: run_cpp("bench_core_native", a.quick))
    py = group("python", lambda: run_python(a.quick or a.quick_python))
    if not port["ghz"]:
        raise SystemExit("bench_core printed no CLOCK line: no clock, no arithmetic limit")
    ghz = port["ghz"]

    print()
    print(f"hitchdyn benchmarks  ({platform.processor() or platform.machine()}, core clock {ghz:.2f} GHz measured "
          f"(dependent imul chain), time-stamp counter {port.get('tsc_ghz', 0):.2f} GHz)")
    print("load average (1 min) before -> after each group: "
          + ", ".join(f"{g} {load_text(v)}" for g, v in loads.items()))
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
    print("C++ kernels (per call; batch means: median / p99 / worst batch) and the arithmetic limit; "
          f"portable {load_text(loads['bench_core'])}, native {load_text(loads['bench_core_native'])}")
    print(f"  {'kernel':30s} {'portable':>10s} {'p99':>9s} {'worst':>9s} {'native':>10s} {'flops':>7s} {'div':>5s}"
          f" {'libm':>5s} {'limit':>8s} {'x limit':>8s} {'CasADi':>9s} {'ratio':>6s}")
    for k, s in P.items():
        if k.startswith(("libm", "fdiv", "casadi_", "pair_")):
            continue
        cas, ratio_txt = casadi_cells(P, k, "o3")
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
              f" {fl:>7s} {dv:>5s} {lb:>5s} {lim_s:>8s} {gap:>8s} {cas:>9s} {ratio_txt:>6s}")
    for k in ("libm_sin", "libm_atan2", "fdiv_chain"):
        if k in P:
            print(f"  {k:30s} {fmt_ns(P[k]['mean']):>10s}   (portable)   {fmt_ns(N.get(k, {}).get('mean')):>10s} (native)")
    print(f"  limit = flops / ({FLOPS_PER_CYCLE:.0f} flops/cycle x {ghz:.2f} GHz): portable SSE2 build, no FMA, scalar"
          " 2 add + 2 mul per cycle; arithmetic only (no libm, no division latency)")
    print("  CasADi = the CasADi-generated C of the same model (bench/casadi_model.py), -O3, portable; ratio ="
          " CasADi / hitchdyn, both timed interleaved (A B A B batches) in bench_core")
    cas_keys = [k[len("casadi_"):] for k in P if k.startswith("casadi_")]
    if cas_keys:
        print(f"  {'CasADi peer (mean per call)':42s} {'hitchdyn':>10s} {'CasADi':>10s} {'ratio':>6s}")
        for ck in cas_keys:
            hd = P.get("pair_" + ck, {}).get("mean")
            cm = P["casadi_" + ck]["mean"]
            print(f"  {ck:42s} {fmt_ns(hd):>10s} {fmt_ns(cm):>10s} {cm / hd if hd else float('nan'):6.2f}")
    else:
        print("  (CasADi peer not built: no casadi in the Python that configured build-bench)")
    print()
    print("sizeof (bytes): " + ", ".join(f"{k} {v}" for k, v in port["sizeof"].items()))
    for n in port["notes"]:
        print("note: " + n)
    print()
    print(f"Python (same run; {load_text(loads['python'])})")
    for k, v in py.items():
        if k == "versions":
            continue
        if k.startswith(("speedup", "sweep_vs", "threads2")):
            print(f"  {k:44s} {v:10.1f}x")
        else:
            print(f"  {k:44s} {fmt_ns(v * 1e9):>10s}")
    print("  versions: " + ", ".join(f"{k} {v}" for k, v in py["versions"].items()))
    refusal = headline_refusal(loads, a.headline, a.quick, ci)
    out = {"portable": port, "native": nat, "python": py, "load": loads, "quick": a.quick,
           "headline": a.headline and not a.quick and not ci and refusal is None}
    with open(BUILD / "bench_results.json", "w") as fh:
        json.dump(out, fh, indent=1)
    if refusal is not None:
        print(refusal, file=sys.stderr)
        print(refusal)
        sys.exit(3)


if __name__ == "__main__":
    main()
