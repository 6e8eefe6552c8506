"""The load bookkeeping of bench/run_all.py: the load average recorded per group, and --headline
refused above the bound (never for quick or CI runs). No timing: the load is a fake."""

import json

import pytest


@pytest.fixture()
def run_all(bench_module):
    return bench_module("run_all.py")


def test_record_load_puts_each_reading_under_its_group(run_all):
    loads = {}
    readings = iter([(0.5, 0.25, 0.125), (1.75, 1.0, 0.5)])
    assert run_all.record_load(loads, "bench_core", "before", lambda: next(readings)) == [0.5, 0.25, 0.12]
    run_all.record_load(loads, "bench_core", "after", lambda: next(readings))
    assert loads == {"bench_core": {"before": [0.5, 0.25, 0.12], "after": [1.75, 1.0, 0.5]}}
    assert run_all.load_text(loads["bench_core"]) == "load 0.50 -> 1.75"


def test_headline_refused_above_the_bound_naming_the_load(run_all):
    assert run_all.HEADLINE_MAX_LOAD == 1.5
    loads = {"bench_core": {"before": [0.4, 0.4, 0.4], "after": [2.31, 1.0, 1.0]}, "python": {"before": [1.2, 1, 1]}}
    msg = run_all.headline_refusal(loads, headline=True, quick=False, ci=False)
    assert msg is not None and "2.31" in msg and "1.5" in msg
    # the 5- and 15-minute averages do not count, only the 1-minute one
    calm = {"g": {"before": [1.5, 4.0, 4.0], "after": [0.9, 3.0, 3.0]}}
    assert run_all.headline_refusal(calm, headline=True, quick=False, ci=False) is None


def test_quick_ci_and_plain_runs_are_never_refused(run_all):
    loads = {"g": {"before": [6.0, 6.0, 6.0]}}
    assert run_all.headline_refusal(loads, headline=True, quick=True, ci=False) is None
    assert run_all.headline_refusal(loads, headline=True, quick=False, ci=True) is None
    assert run_all.headline_refusal(loads, headline=False, quick=False, ci=False) is None
    assert run_all.headline_refusal(loads, headline=True, quick=False, ci=False) is not None


def test_headline_run_on_a_loaded_machine_exits_before_building(run_all, monkeypatch, capsys):
    monkeypatch.setattr(run_all.os, "getloadavg", lambda: (3.25, 2.0, 1.0))
    monkeypatch.delenv("CI", raising=False)

    def no_build(jobs):
        raise AssertionError("a refused headline run must not build")

    monkeypatch.setattr(run_all, "build", no_build)
    monkeypatch.setattr(run_all.sys, "argv", ["run_all.py", "--headline"])
    with pytest.raises(SystemExit) as e:
        run_all.main()
    assert e.value.code == 3
    assert "3.25" in capsys.readouterr().err


def _fake_headline_run(run_all, monkeypatch, tmp_path):
    """run_all.main() as `--headline` outside CI, writing into tmp_path, with the builds and the
    benchmark programs replaced by stand-ins (only the load handling runs for real)."""
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr(run_all, "BUILD", tmp_path)
    monkeypatch.setattr(run_all, "build", lambda jobs: None)
    fake = {"bench": {}, "count": {}, "sizeof": {}, "notes": [], "ghz": 3.0, "tsc_ghz": 2.4}
    monkeypatch.setattr(run_all, "run_cpp", lambda exe, quick: json.loads(json.dumps(fake)))
    monkeypatch.setattr(run_all, "run_python", lambda quick: {"versions": {"python": "3"}})
    monkeypatch.setattr(run_all.sys, "argv", ["run_all.py", "--headline"])


def test_loads_go_into_the_json_and_a_loaded_headline_run_fails(run_all, monkeypatch, tmp_path, capsys):
    """A run past the first check whose load rises later: every group recorded, non-zero exit."""
    readings = iter([1.0] + [2.5] * 20)
    monkeypatch.setattr(run_all.os, "getloadavg", lambda: (next(readings), 1.0, 1.0))
    _fake_headline_run(run_all, monkeypatch, tmp_path)
    with pytest.raises(SystemExit) as e:
        run_all.main()
    assert e.value.code == 3
    out = json.loads((tmp_path / "bench_results.json").read_text())
    assert out["headline"] is False
    assert out["load"]["start"]["before"][0] == 1.0
    for g in ("bench_count", "bench_core", "bench_core_native", "python"):
        assert out["load"][g]["before"][0] == 2.5 and out["load"][g]["after"][0] == 2.5
    assert "python load 2.50 -> 2.50" in capsys.readouterr().out


def test_calm_headline_run_is_marked_headline(run_all, monkeypatch, tmp_path):
    monkeypatch.setattr(run_all.os, "getloadavg", lambda: (0.75, 0.5, 0.5))
    _fake_headline_run(run_all, monkeypatch, tmp_path)
    run_all.main()
    out = json.loads((tmp_path / "bench_results.json").read_text())
    assert out["headline"] is True and out["load"]["python"]["after"] == [0.75, 0.5, 0.5]
