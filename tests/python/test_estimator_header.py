"""EstimatorSchedule.to_c_header and ``hitchdyn estimator``: the header's numbers read back (parsed as
nested lists) equal to the design's matrices bit for bit, padded to the C interface's sizes, and a
core estimator set up from the numbers read back gives the same estimates as the Python Estimator."""

import ast
import re

import numpy as np
import pytest

import hitchdyn as h
from hitchdyn import _core
from hitchdyn.estimation import (ESTIMATOR_GATE, SENSOR_NAMES, Estimator, ProcessNoise, default_sensors,
                                 design_schedule)

P0 = h.nominal()
NOISE = ProcessNoise(car_force=200.0, trailer_force=150.0, force_walk=20.0)
SPEEDS = np.array([80.0, 100.0, 120.0]) / 3.6
NS, NM = _core.MAX_ESTIMATOR_STATES, _core.MAX_ESTIMATOR_MEASUREMENTS
FIELDS = ("m1", "Iz1", "a1", "b1", "c", "m2", "Iz2", "a2", "b2", "Cf", "Cr", "Ct")


def _initializer(text, decl):
    """The C initializer after ``decl =`` as nested Python lists (braces to brackets)."""
    body = text.split(decl + " = ", 1)[1]
    depth, end = 0, 0
    for i, ch in enumerate(body):
        depth += ch == "{"
        depth -= ch == "}"
        if depth == 0:
            end = i + 1
            break
    return ast.literal_eval(body[:end].replace("{", "[").replace("}", "]"))


def _define(text, name):
    return re.search(rf"^#define {name} (\S+)$", text, re.M).group(1)


def _padded(a, shape):
    out = np.zeros(shape)
    out[tuple(slice(0, k) for k in a.shape)] = a
    return out


def _schedule():
    return design_schedule(P0, SPEEDS, default_sensors(hitch_angle=True), NOISE, ("gyro_bias", "acc_bias"))


def test_header_numbers_read_back_bit_for_bit(tmp_path):
    s = _schedule()
    s.to_c_header(tmp_path / "e.h", name="est", params=P0)
    text = (tmp_path / "e.h").read_text()
    n, m = len(s.states), len(s.measurements)
    assert (n, m) == (6, 3)
    assert int(_define(text, "EST_N")) == 3 and int(_define(text, "EST_STATES")) == n
    assert int(_define(text, "EST_MEASUREMENTS")) == m and float(_define(text, "EST_TS")) == s.Ts
    assert "yaw_rate, lateral_acc, hitch_angle" in text and "gyro_bias, acc_bias" in text
    assert _initializer(text, "static const int est_channels[EST_MEASUREMENTS]") == [
        SENSOR_NAMES.index(c) for c in s.measurements]
    assert _initializer(text, "static const double est_gate[HD_MAX_ESTIMATOR_MEASUREMENTS]") == list(ESTIMATOR_GATE)
    assert _initializer(text, "static const hd_params est_params") == [getattr(P0, f) for f in FIELDS]
    pts = _initializer(text, "static const hd_estimator_point est[EST_N]")
    assert len(pts) == 3
    for q, d in zip(pts, s.designs):
        assert len(q) == 8 and q[0] == d.u
        np.testing.assert_array_equal(np.array(q[1]), _padded(d.Ad, (NS, NS)))
        np.testing.assert_array_equal(np.array(q[2]), _padded(d.Bd, (NS, 2)))
        np.testing.assert_array_equal(np.array(q[3]), _padded(d.C, (NM, NS)))
        np.testing.assert_array_equal(np.array(q[4]), _padded(d.D, (NM, 2)))
        K, Si = np.array(q[5]), np.array(q[6])
        assert K.shape == (1 << NM, NS, NM) and Si.shape == (1 << NM, NM, NM)
        for mask in range(1 << NM):
            Kw, Sw = d.subsets.get(mask, (np.zeros((n, m)), np.zeros((m, m))))
            np.testing.assert_array_equal(K[mask], _padded(Kw, (NS, NM)))
            np.testing.assert_array_equal(Si[mask], _padded(Sw, (NM, NM)))
        np.testing.assert_array_equal(np.array(q[7]), _padded(np.diag(d.C @ d.P @ d.C.T + d.R), (NM,)))


def test_a_core_estimator_from_the_header_gives_the_same_estimates(tmp_path):
    s = _schedule()
    s.to_c_header(tmp_path / "e.h")
    text = (tmp_path / "e.h").read_text()
    n, m = len(s.states), len(s.measurements)
    pts = [[np.array(f) for f in q] for q in _initializer(text, "static const hd_estimator_point hd_estimator_schedule"
                                                                  "[HD_ESTIMATOR_SCHEDULE_N]")]
    ns = 1 << m
    core = _core.EstimatorCore(np.array([q[0] for q in pts]), n, m, np.array([q[1][:n, :n] for q in pts]),
                               np.array([q[2][:n] for q in pts]), np.array([q[3][:m, :n] for q in pts]),
                               np.array([q[4][:m] for q in pts]), np.array([q[5][:ns, :n, :m] for q in pts]),
                               np.array([q[6][:ns, :m, :m] for q in pts]), np.array([q[7][:m] for q in pts]),
                               np.array(_initializer(text, "static const double hd_estimator_schedule_gate"
                                                           "[HD_MAX_ESTIMATOR_MEASUREMENTS]")))
    rng = np.random.default_rng(3)
    N = 400
    y = rng.normal(0.0, [0.01, 0.3, 0.002], (N, m))
    y[::7, 2] = np.nan  # a rejected measurement now and then
    valid = np.where(np.arange(N) % 10 == 0, 7, 3)  # the hitch angle every 10th tick
    d = np.c_[0.01 * np.sin(np.arange(N) * 1e-2), np.zeros(N)]
    u = np.linspace(SPEEDS[0], SPEEDS[-1], N)
    want = Estimator(s).run(y, valid, d, u)
    got = core.run(y, valid.astype(float), d, u)
    assert np.any(want[1] == int(h.Status.MeasurementRejected)) and np.any(want[0] != 0)
    for a, b in zip(want, got):
        np.testing.assert_array_equal(a, b)


def test_header_refusals(tmp_path):
    s = _schedule()
    with pytest.raises(h.ParameterError, match="C identifier"):
        s.to_c_header(tmp_path / "x.h", name="1bad")
    with pytest.raises(TypeError, match="params"):
        s.to_c_header(tmp_path / "x.h", params={"m1": 1.0})
    many = design_schedule(P0, np.linspace(60.0, 140.0, _core.MAX_ESTIMATOR_SCHEDULE + 1) / 3.6, default_sensors(),
                           NOISE)
    with pytest.raises(h.ParameterError, match=f"at most {_core.MAX_ESTIMATOR_SCHEDULE}"):
        many.to_c_header(tmp_path / "x.h")
    assert not (tmp_path / "x.h").exists()


def test_cli_estimator(tmp_path, capsys):
    from hitchdyn.__main__ import main

    out = tmp_path / "e.h"
    assert main(["estimator", "--out", str(out), "--preset", "rear_loaded", "--speeds-kph", "80:120:20",
                 "--hitch-angle", "--states", "gyro_bias"]) == 0
    text = out.read_text()
    assert int(_define(text, "HD_ESTIMATOR_SCHEDULE_N")) == 3 and int(_define(text, "HD_ESTIMATOR_SCHEDULE_STATES")) == 5
    rl = h.presets()["rear_loaded"]
    assert _initializer(text, "static const hd_params hd_estimator_schedule_params") == [getattr(rl, f) for f in FIELDS]
    # the default sensor set: gyro and accelerometer
    assert main(["estimator", "--out", str(out), "--speeds-kph", "80:120:20"]) == 0
    assert int(_define(out.read_text(), "HD_ESTIMATOR_SCHEDULE_MEASUREMENTS")) == 2
    for args, word in ((["--out", str(tmp_path / "e.json")], "--out"),
                       (["--out", str(out), "--speeds-kph", "10:180:10"], "at most"),
                       (["--out", str(out), "--noise", "200:150"], "--noise"),
                       (["--out", str(out), "--states", "wind"], "states")):
        capsys.readouterr()
        assert main(["estimator", *args]) == 2
        assert word in capsys.readouterr().err
