"""Reliability at the Python edge: parameter files that would lose data, hang or exhaust memory; the
error types of odd inputs; calls refused up front when their results would not fit the memory budget."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

import hitchdyn as hd
from hitchdyn import HitchdynError, ParameterError
from hitchdyn import control as hc


def _toml_set(p, table=True):
    head = "[params]\n" if table else ""
    return head + "".join(f"{k} = {float(v)!r}\n" for k, v in p.to_dict().items())


# ----------------------------------------------------------------------------- data a file must not drop
def test_units_inside_the_params_table_are_checked(tmp_path, nominal):
    path = tmp_path / "set.toml"
    path.write_text(_toml_set(nominal.replace(m2=1.8)) + '\n[params.units]\nm2 = "t"\n')
    with pytest.raises(ParameterError) as e:
        hd.Params.load(path)
    assert (e.value.field, e.value.value, e.value.bound) == ("m2", "t", "'kg'")
    assert str(e.value).startswith(f"{path}:") and "field 'm2' is stated in 't'" in str(e.value)
    # the same table stating the SI units loads
    path.write_text(_toml_set(nominal) + '\n[params.units]\nm2 = "kg"\nIz2 = "kg m^2"\n')
    assert hd.Params.load(path) == nominal


def test_units_of_a_json_params_object_are_checked(tmp_path, nominal):
    path = tmp_path / "set.json"
    path.write_text(json.dumps({"params": dict(nominal.to_dict(), units={"c": "mm"})}))
    with pytest.raises(ParameterError, match=r"set\.json:\d+: field 'c' is stated in 'mm'") as e:
        hd.Params.load(path)
    assert e.value.field == "c"


def test_a_unit_that_is_not_a_string_or_not_a_field_is_refused(tmp_path, nominal):
    path = tmp_path / "set.toml"
    path.write_text(_toml_set(nominal) + "\n[units]\nm1 = 1000\n")
    with pytest.raises(ParameterError, match="the unit of field 'm1' in 'units' must be a string") as e:
        hd.Params.load(path)
    assert e.value.field == "m1"
    path.write_text(_toml_set(nominal) + '\n[units]\nmass = "kg"\n')
    with pytest.raises(ParameterError, match="unknown field 'mass' in 'units'"):
        hd.Params.load(path)


def test_top_level_fields_beside_a_params_table_are_refused(tmp_path, nominal):
    path = tmp_path / "set.toml"
    path.write_text("m2 = 1500.0\n" + _toml_set(nominal))
    with pytest.raises(ParameterError) as e:
        hd.Params.load(path)
    assert e.value.field == "m2" and e.value.value == 1500.0
    assert str(e.value).startswith(f"{path}:1: field 'm2' is given at top level and a [params] table exists")
    path.write_text("version = 2\n" + _toml_set(nominal))
    with pytest.raises(HitchdynError, match=rf"{path.name}:1: unknown top-level key 'version'"):
        hd.Params.load(path)
    # notes beside the table are allowed
    path.write_text('name = "mine"\ndescription = "a caravan"\n' + _toml_set(nominal))
    assert hd.Params.load(path) == nominal


def test_a_json_key_given_twice_is_refused(tmp_path, nominal):
    path = tmp_path / "set.json"
    body = json.dumps(nominal.to_dict(), indent=1)
    path.write_text(body.replace('"m2": 1200.0', '"m2": 1200.0,\n "m2": 1800.0'))
    with pytest.raises(HitchdynError, match=r"set\.json:\d+: key 'm2' is given twice"):
        hd.Params.load(path)
    path.write_text(json.dumps({"params": nominal.to_dict(), "units": {"m1": "kg"}}).replace(
        '"units": {', '"units": {"m1": "kg", '))
    with pytest.raises(HitchdynError, match="key 'm1' is given twice"):
        hd.Params.load(path)


# ----------------------------------------------------------------------------- files that are not files
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "set.toml"
    os.mkfifo(fifo)
    out = {}

    def load():
        try:
            hd.Params.load(fifo)
        except Exception as e:  # noqa: BLE001 - the test reads the type below
            out["error"] = e

    th = threading.Thread(target=load, daemon=True)
    th.start()
    th.join(10.0)
    if th.is_alive():  # unblock the reader (the old code blocks in open) so the test run can go on
        with open(fifo, "w"):
            pass
        th.join(5.0)
        pytest.fail("Params.load blocked on a FIFO")
    e = out["error"]
    assert isinstance(e, ParameterError) and e.field == "path" and str(e) == f"{fifo}: is a FIFO; path must name a regular file"


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_a_device_is_refused_unread(tmp_path):
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    with pytest.raises(ParameterError, match="zero.json: is a device; path must name a regular file") as e:
        hd.Params.load(link)
    assert e.value.field == "path"


def test_a_file_past_the_size_cap_is_refused(tmp_path, nominal):
    path = tmp_path / "big.toml"
    text = _toml_set(nominal)
    path.write_text(text + "#" * (hd.MAX_FILE_BYTES - len(text) - 1) + "\n")
    assert path.stat().st_size == hd.MAX_FILE_BYTES
    assert hd.Params.load(path) == nominal  # at the cap: read
    with open(path, "a") as f:
        f.write("#")
    with pytest.raises(ParameterError) as e:
        hd.Params.load(path)
    assert e.value.field == "path" and f"holds {hd.MAX_FILE_BYTES + 1} bytes" in str(e.value)
    assert e.value.bound == f"<= {hd.MAX_FILE_BYTES} bytes"


def test_the_suffix_is_checked_before_the_file_is_opened(tmp_path):
    with pytest.raises(ParameterError, match="unknown file type '.yaml'") as e:
        hd.Params.load(tmp_path / "absent.yaml")
    assert e.value.field == "path"
    with pytest.raises(FileNotFoundError):  # a missing file stays an OSError
        hd.Params.load(tmp_path / "absent.toml")


# ----------------------------------------------------------------------------- error types
def test_a_directory_is_a_parameter_error(tmp_path):
    d = tmp_path / "set.toml"
    d.mkdir()
    with pytest.raises(ParameterError, match="set.toml: is a directory; path must name a regular file") as e:
        hd.Params.load(d)
    assert e.value.field == "path" and e.value.value == str(d)


@pytest.mark.parametrize("suffix,text", [(".json", "[" * 200000 + "]" * 200000),
                                          (".toml", "a = " + "[" * 100000 + "]" * 100000 + "\n")])
def test_deep_nesting_is_a_value_error(tmp_path, suffix, text):
    path = tmp_path / f"deep{suffix}"
    path.write_text(text)
    with pytest.raises(HitchdynError, match=rf"deep\{suffix}: cannot parse"):
        hd.Params.load(path)


def test_an_integer_too_long_to_convert_is_a_parse_error(tmp_path, nominal):
    path = tmp_path / "long.json"
    path.write_text(json.dumps(nominal.to_dict()).replace("1200.0", "1" * 5000))
    with pytest.raises(HitchdynError, match=r"long\.json: cannot parse"):
        hd.Params.load(path)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "hitchdyn", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


def test_cli_exits_2_with_one_line_on_a_bad_file(tmp_path):
    d = tmp_path / "dir.toml"
    d.mkdir()
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200000 + "]" * 200000)
    for bad in (d, deep):
        r = _cli("schedule", "--params", str(bad), "--out", str(tmp_path / "s.json"), cwd=tmp_path)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("hitchdyn: error: --params: "), r.stderr


@pytest.fixture(scope="module")
def controller():
    p = hd.nominal()
    s = hc.design_schedule(p, np.array([20.0, 40.0]), "full")
    return p, hc.Controller(p, s, Ts=1e-3)


def test_a_controller_ratio_past_an_int_is_a_parameter_error(controller):
    p, c = controller
    dt = c.Ts / 2**31  # Ts / dt = 2^31: one past what the core counts in
    t = np.arange(3) * dt
    with pytest.raises(ParameterError) as e:
        hc.simulate_closed_loop(p, 30.0, c, t, np.zeros(3))
    assert e.value.field == "t" and e.value.bound == f"Ts / dt <= {2**31 - 1}"
    assert "Ts / dt = 2.14748e+09 must be <= 2147483647" in str(e.value)
    # just inside: runs
    dt = c.Ts / (2**31 - 1)
    r = hc.simulate_closed_loop(p, 30.0, c, np.arange(3) * dt, np.zeros(3))
    assert r.ticks == 1 and r.plant_status == hd.Status.Ok


# ----------------------------------------------------------------------------- the memory budget
def test_a_simulation_past_the_memory_budget_is_refused(nominal):
    n = hd.MEMORY_BUDGET // 192 + 1  # 192 bytes per sample with forces
    t = np.arange(n, dtype=float) * 1e-3
    with pytest.raises(ParameterError) as e:
        hd.simulate(nominal, 20.0, np.zeros(4), t, np.zeros(3))
    need = int(str(e.value).split(" would need ")[1].split(" bytes")[0])
    assert need == n * 192 > hd.MEMORY_BUDGET
    assert e.value.field == "t" and e.value.value == n


def test_the_budget_is_one_constant_and_counts_what_is_asked(nominal, monkeypatch):
    monkeypatch.setattr(hd._model, "MEMORY_BUDGET", 100 * 150)
    t, x0 = np.arange(101) * 1e-3, np.zeros(4)
    with pytest.raises(ParameterError, match="hitchdyn.MEMORY_BUDGET = 15000 bytes"):
        hd.simulate(nominal, 20.0, x0, t, np.zeros(3))  # 192 bytes a sample with the forces
    assert hd.simulate(nominal, 20.0, x0, t, np.zeros(3), forces=False).ok  # 120 without


def test_a_closed_loop_run_past_the_memory_budget_is_refused(controller, monkeypatch):
    p, c = controller
    monkeypatch.setattr(hd._model, "MEMORY_BUDGET", 92 * 1000)
    t = np.arange(1001) * 1e-3
    with pytest.raises(ParameterError, match=r"^t: 1001 samples of a closed-loop run would need 92092 bytes") as e:
        hc.simulate_closed_loop(p, 30.0, c, t, np.zeros(t.size))
    assert e.value.field == "t" and e.value.value == 1001
    assert hc.simulate_closed_loop(p, 30.0, c, t[:1000], np.zeros(1000)).plant_status == hd.Status.Ok


def test_a_sweep_past_the_memory_budget_is_refused(nominal):
    n = hd.MEMORY_BUDGET // 1200 + 1  # 1200 bytes per point of the 4-state model
    with pytest.raises(ParameterError, match=rf"^speeds: {n} points of a modal sweep would need {n * 1200} bytes") as e:
        hd.analysis.speed_sweep(nominal, np.linspace(1.0, 50.0, n))
    assert e.value.field == "speeds" and e.value.value == n
    with pytest.raises(ParameterError, match=rf"^values: {n} points of a modal sweep"):
        hd.sweep(nominal, "m2", np.linspace(500.0, 2000.0, n), 20.0)


def test_a_grid_past_the_memory_budget_is_refused(nominal):
    with pytest.raises(ParameterError) as e:
        hd.grid(nominal, "m2", np.linspace(500.0, 2000.0, 9000), "Ct", np.linspace(5e4, 2e5, 9000), 20.0)
    assert e.value.field == "values1, values2" and e.value.value == 9000 * 9000
    assert f"would need {9000 * 9000 * 32} bytes" in str(e.value)


# ----------------------------------------------------------------------------- Ctrl-C stops long calls
_LONG_CALLS = {
    "grid": "hd.grid(p, 'm2', np.linspace(500.0, 2500.0, 150), 'b2/l2', np.linspace(0.02, 0.2, 150), 20.0, "
            "critical=True)",
    "sweep": "hd.analysis.speed_sweep(p, np.linspace(1.0, 60.0, 1_500_000))",
}


@pytest.mark.skipif(sys.platform == "win32", reason="sends SIGINT")
@pytest.mark.parametrize("call", sorted(_LONG_CALLS))
def test_ctrl_c_stops_a_long_call(call):
    """A long C++ call in a subprocess gets SIGINT about 1 s in: it must end with KeyboardInterrupt
    having used at most 3 s of CPU in the call (1 s before the signal, at most 2 s more to stop).
    Uninterrupted, the calls take far more: 8.5 s of CPU (sweep) and 19.8 s (grid) on the idle 2-core
    machine. The bound is on the child's own CPU time, not on the wall clock, so that a loaded machine
    (the C++ jobs beside pytest in CI) stretches neither side of it: a call that ignored SIGINT would
    run to its end, and its CPU time with it."""
    import signal
    import time

    # the child restores Python's SIGINT handler: a parent started in the background by a shell without
    # job control passes SIGINT on as ignored, and Python then installs no handler of its own
    script = ("import signal, sys, time, numpy as np, hitchdyn as hd\n"
              "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
              "p = hd.nominal()\n"
              "print('ready', flush=True)\n"
              "c0 = time.process_time()\n"
              "try:\n"
              f"    {_LONG_CALLS[call]}\n"
              "except KeyboardInterrupt:\n"
              "    print('interrupted', time.process_time() - c0, flush=True)\n"
              "    sys.exit(3)\n"
              "print('finished', time.process_time() - c0, flush=True)\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120.0)  # a hang guard only
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"{call}: still running 120 s after SIGINT")
    word, cpu = out.split()
    assert proc.returncode == 3 and word == "interrupted", (out, err)
    assert float(cpu) < 3.0, f"{call}: {cpu} s of CPU in the call before it stopped"


def test_an_ill_conditioned_riccati_message_gives_only_what_was_computed():
    """IllConditioned used to print "residual 0, rcond nan": numbers the solve never reached."""
    A = np.array([[0.28485819, 0.11456381], [-0.45180966, 0.31389039]])
    B = np.array([[-6.07951684e75, 6.57956237e75], [4.12777850e75, 3.33024060e75]])
    with pytest.raises(hd.RiccatiError) as e:  # G H overflows in the doubling iteration
        hc.dlqr(A, B, 1.4604643109369994e92 * np.eye(2), 2.3948175083964705e-152 * np.eye(2))
    assert e.value.status == hd.Status.IllConditioned
    assert str(e.value).endswith("the iteration overflowed (the matrix to factor is not finite); scale the problem")
    with pytest.raises(hd.RiccatiError) as e:  # b^2 X overflows in the doubling: a non-finite X
        hc.dlqr(np.array([[-2.38810818]]), np.array([[7.40973817e+67]]), 1e277 * np.eye(1), 1e-138 * np.eye(1))
    assert e.value.status == hd.Status.IllConditioned
    assert str(e.value).endswith("IllConditioned): the solution is not finite")


def test_lqr_with_weights_at_the_ends_of_the_range_is_its_closed_form():
    """lqr(1, 1, 1e300, 1e-300) was refused (its Hamiltonian's blocks 1e300 and 1e-300 apart); the
    weights' uniform scaling solves it. Scalar CARE 2 a X - X^2 b^2 / r + q = 0: X = r (1 + sqrt(1 + q / r))
    = 1 to rounding here (r sqrt(q / r) = sqrt(q r) = 1), K = X b / r = 1e300."""
    K, X, E = hc.lqr(np.eye(1), np.eye(1), 1e300 * np.eye(1), 1e-300 * np.eye(1))
    assert abs(X[0, 0] - 1.0) <= 4 * np.finfo(float).eps
    assert abs(K[0, 0] / 1e300 - 1.0) <= 4 * np.finfo(float).eps
    assert E[0].real < 0
