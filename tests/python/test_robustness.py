"""hitchdyn.robustness: the distribution and its per-sample streams, the vectorized critical speeds
against closed_loop_critical_speed, and montecarlo's identical results across chunk sizes and
executors (in-process, concurrent.futures, a Dask LocalCluster with 2 worker processes)."""

from __future__ import annotations

import concurrent.futures as cf
import math
import sys

import numpy as np
import pytest

import hitchdyn as hd
from hitchdyn import _core
from hitchdyn import robustness as rb
from hitchdyn.control import closed_loop_critical_speed, design_schedule

SPEEDS = np.array([20.0, 60.0, 90.0, 120.0, 150.0]) / 3.6


@pytest.fixture(scope="module")
def setup():
    p = hd.nominal()
    return p, [design_schedule(p, SPEEDS, "full"), design_schedule(p, SPEEDS, "vehicle")]


def _params_of(row) -> hd.Params:
    return hd.Params(**dict(zip(hd.FIELDS, map(float, row))))


# ----------------------------------------------------------------------------- the distribution
@pytest.mark.parametrize("field, value", [("mass_ratio", (1.0, 0.5)), ("mass_ratio", (0.0, 1.0)),
                                          ("radius_of_gyration", (math.nan, 2.0)), ("nose_load", (0.1, 0.6)),
                                          ("trailer_tyre", (0.5,)), ("car_tyre", "ab"), ("speed", (0.1, 30.0)),
                                          ("speed", (20.0, math.inf))])
def test_distribution_refuses_bad_ranges_naming_the_field(field, value):
    with pytest.raises(hd.ParameterError) as e:
        rb.Distribution(**{field: value})
    assert e.value.field == field
    assert field in str(e.value) and e.value.bound


def test_distribution_refuses_non_numbers_naming_the_field():
    with pytest.raises(TypeError, match="nose_load must be a real number"):
        rb.Distribution(nose_load=(None, 0.1))
    with pytest.raises(TypeError, match="speed must be a real number"):
        rb.Distribution(speed=(20.0, True))


def test_samples_follow_the_distribution_and_pass_validation(nominal):
    d = rb.Distribution()
    P, U, draws, seeds, res = rb._sample(nominal, d, 11, np.arange(400))
    for k in rb._DRAWS:
        lo, hi = getattr(d, k)
        assert np.all((draws[k] >= lo) & (draws[k] <= hi)), k
    i = {f: j for j, f in enumerate(hd.FIELDS)}
    np.testing.assert_allclose(P[:, i["m2"]], draws["mass_ratio"] * nominal.m1, rtol=1e-15)
    np.testing.assert_allclose(P[:, i["Iz2"]], P[:, i["m2"]] * draws["radius_of_gyration"] ** 2, rtol=1e-14)
    np.testing.assert_allclose(P[:, i["b2"]] / (P[:, i["a2"]] + P[:, i["b2"]]), draws["nose_load"], rtol=1e-12)
    np.testing.assert_allclose(P[:, i["a2"]] + P[:, i["b2"]], nominal.l2, rtol=1e-14)
    assert np.array_equal(U, draws["speed"])
    # the car's own fields are the nominal's
    for f in ("m1", "Iz1", "a1", "b1", "c"):
        assert np.all(P[:, i[f]] == getattr(nominal, f))
    # at the nominal's own nose load and unit factors the stiffnesses are the nominal's
    q, _ = rb._sample_one(nominal.to_dict(), rb._axle_loads(nominal.to_dict(), nominal.b2 / nominal.l2, nominal.m2),
                          rb.Distribution(mass_ratio=(nominal.m2 / nominal.m1,) * 2, nose_load=(nominal.b2 / nominal.l2,) * 2,
                                          trailer_tyre=(1.0, 1.0), car_tyre=(1.0, 1.0)), np.random.default_rng(0))
    for f in ("Cf", "Cr", "Ct"):
        assert q[f] == pytest.approx(getattr(nominal, f), rel=1e-12)
    # more nose load: more load on the car's rear axle, less on its front axle
    assert np.corrcoef(draws["nose_load"] * P[:, i["m2"]], P[:, i["Cr"]] / draws["car_tyre"])[0, 1] > 0.9
    assert np.all(res == 0)
    for row in P[:20]:
        _params_of(row)
    assert seeds.dtype == np.uint64 and np.unique(seeds).size == seeds.size


def test_a_sample_is_its_own_stream(nominal):
    d = rb.Distribution()
    P, U, draws, seeds, _ = rb._sample(nominal, d, 5, np.arange(30))
    idx = np.array([29, 3, 17])
    P2, U2, _, seeds2, _ = rb._sample(nominal, d, 5, idx)
    assert np.array_equal(P2, P[idx]) and np.array_equal(U2, U[idx]) and np.array_equal(seeds2, seeds[idx])
    # the stream of sample i is SeedSequence(seed).spawn(n)[i]
    child = np.random.SeedSequence(5).spawn(30)[17]
    first = np.random.Generator(np.random.PCG64(child)).uniform(*d.mass_ratio)
    assert first == draws["mass_ratio"][17]
    assert not np.array_equal(rb._sample(nominal, d, 6, idx)[0], P2)


def test_invalid_draws_are_resampled_and_counted(nominal):
    # heavy caravans with a large nose load unload the car's front axle past zero (Cf <= 0): those draws
    # are drawn again from the sample's own stream
    d = rb.Distribution(mass_ratio=(0.5, 5.0), nose_load=(0.2, 0.5))
    P, _, draws, _, res = rb._sample(nominal, d, 3, np.arange(200))
    assert res.sum() > 0 and np.any(res == 0)
    for row in P:
        _params_of(row)
    P2, _, _, _, res2 = rb._sample(nominal, d, 3, np.arange(200))
    assert np.array_equal(P, P2) and np.array_equal(res, res2)
    with pytest.raises(hd.ParameterError) as e:
        rb._sample(nominal, rb.Distribution(mass_ratio=(5.0, 10.0), nose_load=(0.4, 0.5)), 3, np.arange(2))
    assert e.value.field == "distribution"


# ----------------------------------------------------------------------------- the linear loop
def test_vectorized_plant_is_the_core_linear_model(nominal):
    P, _, _, _, _ = rb._sample(nominal, rb.Distribution(), 2, np.arange(25))
    P = np.vstack([P, [list(q.to_dict().values()) for q in hd.presets().values()]])
    Ac, A0, A2, b2 = rb._plant(P)
    for i in range(P.shape[0]):
        for u in (1.0, 17.0, 60.0):
            A, B = hd.linear_model(_params_of(P[i]), u)
            np.testing.assert_allclose(Ac[i] + A0[i] / u + A2[i] * u, A, rtol=1e-12, atol=1e-12 * np.max(np.abs(A)))
            np.testing.assert_allclose(b2[i], B[:, 1], rtol=1e-12, atol=1e-12 * np.max(np.abs(B)))


def test_characteristic_polynomial_and_the_hurwitz_scan(setup):
    p, scheds = setup
    M = np.random.default_rng(4).normal(size=(40, 4, 4)) * np.array([1.0, 10.0, 0.1, 3.0])
    c = np.stack(rb._charpoly(M), -1)
    ref = np.array([np.real(np.poly(np.linalg.eigvals(m)))[1:] for m in M])
    np.testing.assert_allclose(c, ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(ref)))
    # the scan's test decides as the eigenvalues do at every grid point, over a wide spread of trailers
    # (tail-heavy ones included) and every scheme
    d = rb.Distribution(mass_ratio=(0.3, 1.5), radius_of_gyration=(1.0, 2.8), nose_load=(-0.1, 0.12))
    P, _, _, _, _ = rb._sample(p, d, 21, np.arange(12))
    plant = rb._plant(P)
    seen = 0
    for s in [None] + [rb._sched_tuple(x) for x in scheds]:
        us = rb._scan_points(s, rb.U_MIN, rb.U_MAX, rb.SCAN_STEP)
        grid = np.broadcast_to(us, (12, us.size))
        by_eig = rb._abscissa(plant, np.arange(12), grid, s) >= 0
        assert np.array_equal(rb._unstable(plant, np.arange(12), grid, s), by_eig)
        seen += int(by_eig.sum())
    assert 0 < seen < 4 * 12 * us.size


def test_design_params_default_is_the_plant(setup):
    p, (full, _) = setup
    q = hd.presets()["caravan_single_axle"]
    assert closed_loop_critical_speed(q, None, design_params=q) == closed_loop_critical_speed(q, None)
    assert closed_loop_critical_speed(p, full, design_params=p) == closed_loop_critical_speed(p, full)
    with pytest.raises(TypeError, match="design_params"):
        closed_loop_critical_speed(p, full, design_params=p.to_dict())


def test_vectorized_critical_speeds_match_closed_loop_critical_speed(setup):
    p, scheds = setup
    # a spread that reaches the open loop's snaking speeds inside the scan
    d = rb.Distribution(mass_ratio=(0.7, 1.2), radius_of_gyration=(1.8, 2.6), nose_load=(0.0, 0.06))
    P, _, _, _, _ = rb._sample(p, d, 9, np.arange(8))
    open_ = rb.critical_speeds(P)
    assert np.sum(np.isfinite(open_)) >= 4
    for s in [None] + scheds:
        cs = open_ if s is None else rb.critical_speeds(P, s, design_params=p)
        for i in range(P.shape[0]):
            ref = closed_loop_critical_speed(_params_of(P[i]), s, rb.U_MAX, rb.U_MIN, design_params=p)
            if math.isinf(ref):
                assert math.isinf(cs[i])
            else:
                assert cs[i] == pytest.approx(ref, rel=1e-8)
    # the plant's own critical speed (analysis.critical_speed) is the open loop's
    for i in np.flatnonzero(np.isfinite(open_))[:3]:
        assert open_[i] == pytest.approx(hd.critical_speed(_params_of(P[i]), rb.U_MAX), rel=1e-6)


def test_critical_speeds_refuse_bad_rows(setup):
    p, (full, _) = setup
    with pytest.raises(hd.ParameterError, match=r"shape \(k, 12\)"):
        rb.critical_speeds(np.zeros((2, 11)))
    bad = np.array([list(p.to_dict().values())])
    bad[0, 0] = -1.0
    with pytest.raises(hd.ParameterError, match=r"P\[0\]"):
        rb.critical_speeds(bad)
    with pytest.raises(TypeError, match="design_params"):
        rb.critical_speeds(bad[:, :] * 0 + np.array(list(p.to_dict().values())), full)


# ----------------------------------------------------------------------------- montecarlo


def _same(a, b):
    assert a.dtype == b.dtype and a.shape == b.shape
    for f in a.dtype.names:
        np.testing.assert_array_equal(a[f], b[f], err_msg=f)


def test_montecarlo_rows_and_fields(setup):
    p, scheds = setup
    calls = []
    t = {}
    r = rb.montecarlo(p, scheds, 6, 123, chunk_size=4, progress=lambda done, total: calls.append((done, total)),
                      timings=t)
    assert r.shape == (18,)
    assert list(r["scheme"][:3]) == ["open", "full", "vehicle"]
    assert np.array_equal(r["sample"], np.repeat(np.arange(6), 3))
    assert calls[-1] == (6, 6) and len(calls) == 2
    assert set(t) == {"sampling", "critical_speeds", "cases", "total"} and all(v >= 0 for v in t.values())
    ok = int(_core.Status.Ok)
    assert np.array_equal(r["stable"], (r["status"] == ok) & (r["abscissa"] < 0))
    o = r[r["scheme"] == "open"]
    assert np.array_equal(o["critical_speed_open"], o["critical_speed_closed"])
    assert np.all(r["critical_speed_open"][1::3] == o["critical_speed_open"])
    # the open loop's rear steer is zero
    assert np.all(o["peak_rear_steer"] == 0.0)
    # the sampled parameters are those of the stream
    P, U, _, _, _ = rb._sample(p, rb.Distribution(), 123, np.arange(6))
    assert np.array_equal(r["u"][::3], U) and np.array_equal(r["m2"][::3], P[:, 5])


def test_montecarlo_is_the_same_whatever_the_chunks_and_executor(setup, monkeypatch):
    p, scheds = setup
    base = rb.montecarlo(p, scheds, 7, 99, chunk_size=7, progress=False)
    _same(base, rb.montecarlo(p, scheds, 7, 99, chunk_size=2, progress=False))
    _same(base, rb.montecarlo(p, scheds, 7, 99, chunk_size=3, progress=False, threads=1))
    _same(base, rb.montecarlo(p, scheds, 7, 99, chunk_size=5))  # a tqdm bar where tqdm is installed
    with cf.ThreadPoolExecutor(2) as ex:
        _same(base, rb.montecarlo(p, scheds, 7, 99, executor=ex, chunk_size=3, progress=False))
    with cf.ProcessPoolExecutor(2) as ex:
        _same(base, rb.montecarlo(p, scheds, 7, 99, executor=ex, chunk_size=4, progress=False))
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    _same(base, rb.montecarlo(p, scheds, 7, 99, chunk_size=7))  # without tqdm: no bar
    other = rb.montecarlo(p, scheds, 7, 100, chunk_size=7, progress=False)
    assert not np.array_equal(other["m2"], base["m2"])


def test_montecarlo_on_a_dask_local_cluster(setup):
    distributed = pytest.importorskip("distributed")
    p, scheds = setup
    base = rb.montecarlo(p, scheds, 6, 7, chunk_size=6, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        calls = []
        got = rb.montecarlo(p, scheds, 6, 7, executor=client, chunk_size=2, progress=lambda d, n: calls.append(d))
        assert sorted(calls) == calls and calls[-1] == 6
        shown = rb.montecarlo(p, scheds, 6, 7, executor=client, chunk_size=4)  # Dask's own progress bar
    _same(base, got)
    _same(base, shown)


def test_montecarlo_as_frame(setup, monkeypatch):
    pd = pytest.importorskip("pandas")
    p, scheds = setup
    df = rb.montecarlo(p, scheds[0], 2, 1, as_frame=True, progress=False)
    assert isinstance(df, pd.DataFrame) and list(df.columns) == [f for f, _ in rb.RESULT_FIELDS] and len(df) == 4
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"hitchdyn\[pandas\]"):
        rb.montecarlo(p, scheds[0], 2, 1, as_frame=True)


@pytest.mark.parametrize("kw, field", [(dict(n=0), "n"), (dict(seed=-1), "seed"), (dict(manoeuvre="slalom"), "manoeuvre"),
                                       (dict(road="ice"), "road"), (dict(chunk_size=0), "chunk_size"),
                                       (dict(threads=-1), "threads")])
def test_montecarlo_refuses_bad_arguments(setup, kw, field):
    p, scheds = setup
    a = dict(n=2, seed=1)
    a.update(kw)
    with pytest.raises(hd.ParameterError) as e:
        rb.montecarlo(p, scheds, a.pop("n"), a.pop("seed"), **a)
    assert e.value.field == field


def test_montecarlo_refuses_bad_types(setup):
    p, scheds = setup
    with pytest.raises(TypeError, match="schedule"):
        rb.montecarlo(p, "full", 2, 1)
    with pytest.raises(TypeError, match="p must"):
        rb.montecarlo(p.to_dict(), scheds, 2, 1)
    with pytest.raises(TypeError, match="distribution"):
        rb.montecarlo(p, scheds, 2, 1, distribution={"speed": (20, 30)})
    with pytest.raises(TypeError, match="executor"):
        rb.montecarlo(p, scheds, 2, 1, executor=object())
    with pytest.raises(hd.ParameterError, match="distinct"):
        rb.montecarlo(p, [scheds[0], scheds[0]], 2, 1)


# ----------------------------------------------------------------------------- the study's part (F17)
def test_robustness_study_part_reports_what_the_table_says(tmp_path):
    from hitchdyn import _robustness_study as rs
    from hitchdyn._control_study import SCHEMES3, make_setup

    p = hd.nominal()
    findings, figs = rs.run(p, tmp_path, 8)
    assert figs == ["fig_robustness.png"] and (tmp_path / figs[0]).stat().st_size > 10_000
    (f,) = findings
    assert f.id == "F17" and f.figures == figs
    setup = make_setup(p, "default")
    table = rb.montecarlo(p, [setup.schedules[s] for s in SCHEMES3], 8, rs.SEED, progress=False)
    o = table[table["scheme"] == "open"]
    holds = True
    for s in SCHEMES3:
        r = table[table["scheme"] == s]
        lower = np.mean(r["critical_speed_closed"] < o["critical_speed_open"])
        raise_ = np.mean(r["peak_hitch_angle"] > rs.RAISE_FACTOR * o["peak_hitch_angle"])
        stable = np.mean(r["stable"])
        assert f.measured[f"{s}_share_lowering_critical_speed"] == lower
        assert f.measured[f"{s}_share_raising_peak_hitch_angle"] == raise_
        assert f.measured[f"{s}_share_stable"] == stable
        assert f.measured[f"{s}_share_lowering_or_raising"] == np.mean(
            (r["critical_speed_closed"] < o["critical_speed_open"]) | (r["peak_hitch_angle"] > rs.RAISE_FACTOR * o["peak_hitch_angle"]))
        holds &= lower <= rs.LOWER_SHARE and stable >= rs.STABLE_SHARE and raise_ <= rs.RAISE_SHARE
    assert f.holds == holds
    # the worst-trailer table lists ten distinct samples (here all eight), with their parameters
    rows = [ln for ln in f.note.splitlines() if ln.startswith("| ") and not ln.startswith("| sample")]
    assert len(rows) == 8 and len({ln.split("|")[1] for ln in rows}) == 8
    m2 = {int(r["sample"]): r["m2"] for r in o}
    for ln in rows:
        cells = [c.strip() for c in ln.split("|")[1:-1]]
        assert float(cells[1]) == pytest.approx(m2[int(cells[0])], abs=0.5)


def test_cli_robustness_argument(tmp_path, monkeypatch):
    from hitchdyn import __main__ as cli
    from hitchdyn import study

    seen = {}
    monkeypatch.setattr(study, "run", lambda p, out, progress=None, robustness=0: seen.update(n=robustness))
    assert cli.main(["study", "--out", str(tmp_path), "--quiet", "--robustness", "12"]) == 0
    assert seen["n"] == 12
    with pytest.raises(SystemExit) as e:
        cli.main(["study", "--out", str(tmp_path), "--robustness", "-3"])
    assert e.value.code == 2


def test_study_refuses_a_bad_robustness_count(tmp_path):
    from hitchdyn import study

    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="robustness"):
            study.run(hd.nominal(), tmp_path, progress=False, robustness=bad)
    assert not any(tmp_path.iterdir())


def test_study_runs_the_robustness_part_after_the_estimation_part(tmp_path, monkeypatch):
    import types

    from hitchdyn import study

    calls = []

    def part(name, ids):
        mod = types.ModuleType(f"hitchdyn.{name}")

        def run(p, out, *a):
            calls.append((name, a[:-1]))
            return [study.Finding(i, "t", "p", {"x": 1.0}, i != "F17") for i in ids], []

        mod.run = run
        monkeypatch.setitem(sys.modules, f"hitchdyn.{name}", mod)

    part("_control_study", ["F10"])
    part("_estimation_study", ["F14"])
    part("_robustness_study", ["F17"])
    # the paper's figures are covered in test_study.py: stand-ins keep this test fast
    monkeypatch.setattr(study, "_fig2", lambda p, out: (study.Finding("F1", "t", "p", {}, True),
                                                        study.Finding("F2", "t", "p", {}, True), "f.png"))
    for name in ("_fig3", "_fig4", "_fig5", "_fig67", "_fig8", "_fig9", "_fig10"):
        monkeypatch.setattr(study, name, lambda p, out, n=name: study.Finding(n, "t", "p", {}, True))
    monkeypatch.setattr(study, "_map", lambda p, out: "map.png")
    findings, report = study.run(hd.nominal(), tmp_path, progress=False, robustness=25)
    assert [c[0] for c in calls] == ["_control_study", "_estimation_study", "_robustness_study"]
    assert calls[-1][1] == (25,)
    assert [f.id for f in findings][-1] == "F17"
    assert "### F17: does not hold" in report.read_text()
    calls.clear()
    study.run(hd.nominal(), tmp_path, progress=False)
    assert [c[0] for c in calls] == ["_control_study", "_estimation_study"]
