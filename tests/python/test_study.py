"""The study command: every figure and the report, findings whose numbers agree with direct
computations, and the command line's handling of bad input."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import hitchdyn
from hitchdyn import study

from reference import model as ref  # tests/ is on the path (conftest.py)

FIGURES = ["fig2_root_locus_speed.png", "fig3_step_steer.png", "fig4_root_locus_mass.png", "fig5_root_locus_cg.png",
           "fig6_equilibria_steer.png", "fig7_equilibria_speed.png", "fig8_poles_equilibria.png",
           "fig9_bode_r2.png", "fig9_bode_theta.png", "fig9_step.png", "fig10_large_hitch_angle.png", "map_trailer_loading.png"]


@pytest.fixture(scope="module")
def nominal_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    calls = []
    findings, report = study.run(hitchdyn.nominal(), out, progress=lambda done, total: calls.append((done, total)),
                                 control=False)
    return out, findings, report, calls


def test_study_writes_every_figure_and_the_report(nominal_study):
    out, findings, report, calls = nominal_study
    for f in FIGURES:
        assert (out / f).stat().st_size > 10_000, f
    text = report.read_text()
    assert [f.id for f in findings] == [f"F{k}" for k in range(1, 10)]
    for f in findings:
        assert f"### {f.id}: {'holds' if f.holds else 'does not hold'}" in text
        assert f.predicate in text
        assert all(isinstance(v, float) or isinstance(v, int) for v in f.measured.values())
    # every embedded figure exists
    for name in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (out / name).exists(), name
    n = sum(f.holds for f in findings)
    assert text.rstrip().splitlines()[-1] == f"{n} of {len(findings)} findings reproduced"
    # a progress report after each of the nine steps (a figure, or the stability map)
    assert calls == [(k, 9) for k in range(1, 10)]


def test_study_numbers_agree_with_direct_computations(nominal_study):
    _, findings, _, _ = nominal_study
    f = {x.id: x for x in findings}
    p = hitchdyn.nominal()
    u = 120 / 3.6
    ev = np.linalg.eigvals(hitchdyn.linear_model(p, u)[0])
    zeta = np.sort(-ev.real / np.abs(ev))
    assert f["F1"].measured["zeta_trailer"] == pytest.approx(zeta[0], rel=1e-9)
    assert f["F1"].measured["zeta_vehicle"] == pytest.approx(zeta[-1], rel=1e-9)
    bic = np.linalg.eigvals(hitchdyn.bicycle_model(p, u)[0])
    assert f["F1"].measured["lambda_bicycle_im"] == pytest.approx(np.max(bic.imag), rel=1e-9)
    # F6: the sign change of the 2WS hitch-angle gain, by root finding on numpy's solve of (3)
    if ref is not None and not math.isnan(f["F6"].measured["sign_change_kmh"]):
        import scipy.optimize

        pd = p.to_dict()

        def gain(v):
            A, B = ref.linear_model(pd, v)
            return -np.linalg.solve(A, B[:, 0])[3]

        u0 = scipy.optimize.brentq(gain, 20 / 3.6, 160 / 3.6, xtol=1e-12)
        # the study interpolates linearly on a 2.5 km/h grid
        assert f["F6"].measured["sign_change_kmh"] == pytest.approx(u0 * 3.6, abs=0.5)
    # F9: the steer gives the 28 degree steady hitch angle in (A1)
    d = math.radians(f["F9"].measured["delta_f_deg"])
    xe = hitchdyn.equilibrium(p, 15 / 3.6, [d, 0.0, 0.0])
    assert math.degrees(-xe[3]) == pytest.approx(28.0, abs=1e-3)


def _run_cli(args, env_extra=None):
    env = dict(os.environ)
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([sys.executable, "-m", "hitchdyn", *args], capture_output=True, text=True, env=env,
                          timeout=120)


def test_cli_refuses_a_bad_parameter_file(tmp_path):
    bad = tmp_path / "bad.toml"
    d = hitchdyn.nominal().to_dict()
    d["m2"] = -5.0
    bad.write_text("[params]\n" + "\n".join(f"{k} = {v}" for k, v in d.items()) + "\n")
    r = _run_cli(["study", "--out", str(tmp_path / "o"), "--params", str(bad)])
    assert r.returncode == 2
    msg = r.stderr.strip().splitlines()
    assert len(msg) == 1 and "bad.toml:7" in msg[0] and "m2 = -5 kg" in msg[0]
    assert not (tmp_path / "o").exists()
    r = _run_cli(["study", "--out", str(tmp_path / "o"), "--params", str(tmp_path / "nope.toml")])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = _run_cli(["study"])
    assert r.returncode == 2 and "--out" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = _run_cli(["simulate"])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_cli_main_exit_status_when_a_computation_fails(tmp_path, monkeypatch):
    from hitchdyn import __main__ as cli

    def boom(*a, **k):
        raise RuntimeError("singular")

    monkeypatch.setattr(study, "run", boom)
    assert cli.main(["study", "--out", str(tmp_path), "--quiet"]) == 1


def test_plotting_functions_take_ax_none_and_return_a_result_plot():
    import matplotlib.pyplot as plt
    from hitchdyn import plotting

    p = hitchdyn.nominal()
    sw = hitchdyn.sweep(p, "u", np.linspace(5.0, 40.0, 30))
    em = hitchdyn.equilibrium_map(p, 15.0, [[0.01, 0, 0], [0.02, 0, 0]])
    fr = hitchdyn.frequency_response(p, 20.0, np.logspace(-1, 1, 20))
    g = hitchdyn.grid(p, "m2", [800.0, 1600.0], "Ct", [8e4, 1.2e5], 25.0, critical=True)
    r = hitchdyn.simulate(p, 10.0, np.zeros(4), np.linspace(0, 2, 21), [0.02, 0, 0])
    calls = {"root_locus": lambda ax: plotting.root_locus(sw, ax, mark=[10.0, 30.0]),
             "stability_map": lambda ax: plotting.stability_map(g, ax),
             "stability_map critical": lambda ax: plotting.stability_map(g, ax, quantity="critical_speed"),
             "equilibrium_plot": lambda ax: plotting.equilibrium_plot([0.01, 0.02], em, ax),
             "bode_plot": lambda ax: plotting.bode_plot([fr], "theta", ax),
             "time_response": lambda ax: plotting.time_response(r.t, {"r": r.state("r")}, ax),
             "trajectory": lambda ax: plotting.trajectory([r], ax)}
    before = set(plt.get_fignums())
    try:
        for name, call in calls.items():
            n = len(set(plt.get_fignums()) - before)
            res = call(None)
            assert isinstance(res, plotting.ResultPlot), name
            assert len(set(plt.get_fignums()) - before) == n + 1, name  # a new figure
            assert all(a.figure is res.figure for a in res.axes), name
            assert len(res.lines) > 0 and all(getattr(ln, "axes", None) in list(res.axes) for ln in res.lines), name
            # with the caller's axes: drawn there, no new figure
            fig = plt.figure()
            given = fig.subplots(2, 1) if name == "bode_plot" else fig.add_subplot()
            n = len(set(plt.get_fignums()) - before)
            res = call(given)
            assert len(set(plt.get_fignums()) - before) == n, name
            assert res.figure is fig and list(res.axes) == list(np.atleast_1d(given)), name
        ax = plt.figure().add_subplot()
        res = plotting.root_locus(sw, ax)
        assert res[0] is res.lines[0] and len(res) == len(res.lines)
        assert ax.get_xlabel() == "real part [1/s]"
        with pytest.raises(ValueError, match="quantity"):
            plotting.stability_map(g, ax, quantity="speed")
        pair = plt.figure().subplots(2, 1)
        with pytest.warns(DeprecationWarning, match="ax="):
            assert list(plotting.bode_plot([fr], "theta", axes=pair).axes) == list(pair)
        with pytest.raises(TypeError, match="not both"):
            plotting.bode_plot([fr], "theta", pair, axes=pair)
        with pytest.raises(ValueError, match="pair"):
            plotting.bode_plot([fr], "theta", ax)
    finally:
        for n in set(plt.get_fignums()) - before:
            plt.close(n)


def test_a_failing_control_part_still_writes_the_report_then_fails(tmp_path, monkeypatch):
    import importlib
    import importlib.util
    import types

    fake = types.ModuleType("hitchdyn._control_study")

    def run(p, out, progress):
        raise RuntimeError("Riccati diverged")

    fake.run = run
    monkeypatch.setitem(sys.modules, "hitchdyn._control_study", fake)
    real_find = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: object() if name == "hitchdyn._control_study" else real_find(name, *a))
    # the figures themselves are covered above: stand-ins keep this test fast
    def stub(*ids):
        return lambda p, out: tuple(study.Finding(i, "t", "p", {"x": 1.0}, True) for i in ids) + ("f.png",)

    monkeypatch.setattr(study, "_fig2", stub("F1", "F2"))
    for name, fid in [("_fig3", "F3"), ("_fig4", "F4"), ("_fig5", "F5"), ("_fig67", "F6"), ("_fig8", "F7"),
                      ("_fig9", "F8"), ("_fig10", "F9")]:
        monkeypatch.setattr(study, name, lambda p, out, fid=fid: study.Finding(fid, "t", "p", {"x": 1.0}, fid != "F9"))
    monkeypatch.setattr(study, "_map", lambda p, out: "map.png")
    with pytest.raises(RuntimeError, match="Riccati diverged"):
        study.run(hitchdyn.nominal(), tmp_path, progress=False)
    text = (tmp_path / "report.md").read_text()
    assert "the control part failed: RuntimeError: Riccati diverged" in text
    assert text.rstrip().splitlines()[-1] == "8 of 9 findings reproduced"
    assert importlib.import_module("hitchdyn._control_study") is fake
