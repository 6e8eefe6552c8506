"""The cost of reporting progress: a stability map (``hitchdyn.grid``) in one core call
(``progress=False``) and in blocks of rows (``progress=callable``: at most 100 calls), with the same
result bit for bit (checked here too). Not part of run_all.py.

    python bench/bench_progress.py                   # 400 x 400 modal map, then a 40 x 100 critical-speed map
    python bench/bench_progress.py --rows 400 --cols 400 --critical
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import hitchdyn as hd


def _time(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def run(rows: int, cols: int, critical: bool, what: str, repeat: int) -> None:
    p = hd.nominal()
    m2 = np.linspace(300.0, 3000.0, rows)
    frac = np.linspace(-0.2, 0.95, cols)
    kw = dict(scale_inertia1=True, critical=critical, u_max=hd.kph(250.0), what=what)
    calls = []
    load = os.getloadavg()[0]
    t_one, one = _time(lambda: hd.grid(p, "m2", m2, "b2/l2", frac, 25.0, progress=False, **kw), repeat)
    t_blk, blk = _time(lambda: hd.grid(p, "m2", m2, "b2/l2", frac, 25.0, progress=lambda d, t: calls.append(d), **kw),
                       repeat)
    same = all((getattr(one, f) is None and getattr(blk, f) is None) or getattr(one, f).tobytes() == getattr(blk, f).tobytes()
               for f in ("abscissa", "zeta_trailer", "critical_speed", "status"))
    print(f"grid {rows} x {cols} what={what} critical={critical}: one call {t_one:.3f} s, in {len(calls) // repeat} "
          f"blocks {t_blk:.3f} s ({100.0 * (t_blk / t_one - 1.0):+.1f} %), median of {repeat}; bit for bit the same: "
          f"{same}; load average {load:.2f} -> {os.getloadavg()[0]:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int)
    ap.add_argument("--cols", type=int)
    ap.add_argument("--critical", action="store_true")
    ap.add_argument("--what", default="modes", choices=("modes", "abscissa"))
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    if a.rows is None and a.cols is None:
        run(400, 400, False, "modes", a.repeat)
        run(40, 100, True, "modes", 1)
    else:
        run(a.rows or 400, a.cols or 400, a.critical, a.what, a.repeat)


if __name__ == "__main__":
    main()
