"""The FMI 2.0 FMUs of hitchdyn.fmu.export, checked with FMPy as the importer: the model description
reads back with its variables and units, both kinds simulate, Co-Simulation equals hitchdyn.simulate
on the same RK4 steps to rounding, Model Exchange to CVode's tolerance, and a refused parameter set
gives an FMI error status with a log message naming the field."""

import zipfile

import numpy as np
import pytest

import hitchdyn as hd

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402

FIELDS = tuple(hd.FIELDS)
OUTPUTS = ("v", "r", "phi", "theta", "a_y", "r2")


@pytest.fixture(scope="module")
def p():
    return hd.presets()["heavy_caravan"]  # not the nominal set: the start values must carry it


@pytest.fixture(scope="module")
def plant(tmp_path_factory, p):
    path = tmp_path_factory.mktemp("fmu") / "plant.fmu"
    out = hd.fmu.export(path, "nonlinear", params=p, u=hd.kph(90.0))
    assert out == path and path.is_file()
    return path


def _sim(path, kind, logger=None, **kw):
    return fmpy.simulate_fmu(str(path), fmi_type=kind, output=list(OUTPUTS), logger=logger, **kw)


def test_model_description(plant, p):
    md = fmpy.read_model_description(str(plant), validate=True)
    assert md.fmiVersion == "2.0"
    assert md.modelExchange is not None and md.coSimulation is not None
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == hd.fmu.MODEL_IDENTIFIER
    var = {v.name: v for v in md.modelVariables}
    units = dict(zip(FIELDS, ("kg", "kg.m2", "m", "m", "m", "kg", "kg.m2", "m", "m", "N/rad", "N/rad", "N/rad")))
    for f in FIELDS:
        v = var[f]
        assert (v.causality, v.variability, v.unit) == ("parameter", "fixed", units[f]), f
        assert float(v.start) == getattr(p, f), f  # the set exported, to the bit
    assert float(var["u"].start) == hd.kph(90.0) and var["u"].unit == "m/s"
    assert var["model"].type == "Integer" and int(var["model"].start) == 1
    for name in hd.INPUT_NAMES:
        assert (var[name].causality, var[name].unit) == ("input", "rad")
    assert [u.variable.name for u in md.outputs] == list(OUTPUTS)
    assert [u.variable.name for u in md.derivatives] == [f"der({s})" for s in hd.STATE_NAMES]
    assert [var[o].unit for o in OUTPUTS] == ["m/s", "rad/s", "rad/s", "rad", "m/s2", "rad/s"]
    with zipfile.ZipFile(plant) as z:
        assert f"binaries/{hd.fmu.PLATFORM}/{hd.fmu.MODEL_IDENTIFIER}.so" in z.namelist()
    fmpy.dump(str(plant))  # FMPy's own summary reads it


def _steer(t):
    """A lane-change-like front steer [rad] (one sine period of 2 s, 0.02 rad)."""
    return np.where(t < 2.0, 0.02 * np.sin(np.pi * t), 0.0)


def test_co_simulation_equals_simulate(plant, p):
    h = 2e-3
    n = 1500  # 3 s
    t = np.arange(n + 1) * h  # FMPy's communication points: start + k h
    sig = np.zeros(n + 1, dtype=[("time", float), ("delta_f", float)])
    sig["time"], sig["delta_f"] = t, _steer(t)
    res = _sim(plant, "CoSimulation", input=sig, output_interval=h, stop_time=t[-1])
    assert np.array_equal(res["time"], t)
    delta = np.zeros((n + 1, 3))
    delta[:, 0] = _steer(t)
    ref = hd.simulate(p, hd.kph(90.0), np.zeros(4), t, delta, "nonlinear")
    assert ref.ok and ref.x.shape[0] == n + 1
    x = np.column_stack([res[s] for s in hd.STATE_NAMES])
    # the same RK4 steps of the same core: differences of rounding only (the reference steps the
    # state together with the pose, a 7-vector, the FMU the 4 states alone)
    scale = np.max(np.abs(ref.x), axis=0)
    assert np.all(np.max(np.abs(x - ref.x), axis=0) <= 1e-12 * scale), np.max(np.abs(x - ref.x), axis=0) / scale
    assert np.max(np.abs(x[:, 3])) > 1e-3  # the trailer swings: the comparison is not of zeros
    # a_y at t_k after the step: the FMU's inputs are still those held over the step just taken
    held = np.vstack([delta[:1], delta[:-1]])
    ay = np.array([hd.derivatives(p, hd.kph(90.0), xk, dk)[0] for xk, dk in zip(ref.x, held)]) + hd.kph(90.0) * ref.x[:, 1]
    assert np.max(np.abs(res["a_y"] - ay)) <= 1e-12 * np.max(np.abs(ay))
    r2 = ref.x[:, 1] + ref.x[:, 2]
    assert np.max(np.abs(res["r2"] - r2)) <= 1e-12 * np.max(np.abs(r2))


def test_model_exchange_to_the_integrator_tolerance(plant, p):
    # constant steer (FMPy interpolates inputs linearly, hitchdyn holds them: with a constant they agree);
    # the reference: RK4 at 0.1 ms, whose error (of order 1e-12 of the peaks) is far below CVode's
    t = np.arange(0.0, 3.0 + 1e-9, 1e-4)
    ref = hd.simulate(p, hd.kph(90.0), np.zeros(4), t, [0.01, 0.0, 0.0], "nonlinear")
    assert ref.ok

    def error(rtol):
        res = _sim(plant, "ModelExchange", start_values={"delta_f": 0.01}, stop_time=3.0, output_interval=0.01,
                   relative_tolerance=rtol)
        assert res["time"][-1] == pytest.approx(3.0)
        return np.array([np.max(np.abs(res[s] - np.interp(res["time"], t, ref.x[:, k]))) / np.max(np.abs(ref.x[:, k]))
                         for k, s in enumerate(hd.STATE_NAMES)])

    coarse, fine = error(1e-8), error(1e-10)
    # CVode's global error: its local tolerance accumulated over 3 s, measured below 2e-6 of the peaks at
    # rtol 1e-8; and it shrinks with the tolerance (the limit is hitchdyn's trajectory)
    assert np.all(coarse <= 1e-5), coarse
    assert np.all(fine <= coarse / 10), (coarse, fine)


def test_start_values_and_initial_state(tmp_path, p):
    x0 = [0.1, 0.02, -0.01, 0.05]
    path = hd.fmu.export(tmp_path / "x0.fmu", "linear", params=p, u=20.0, x0=x0)
    t = np.arange(201) * 1e-3
    res = _sim(path, "CoSimulation", output_interval=1e-3, stop_time=t[-1])
    ref = hd.simulate(p, 20.0, x0, t, [0.0, 0.0, 0.0], "linear")
    x = np.column_stack([res[s] for s in hd.STATE_NAMES])
    assert np.allclose(x[0], x0, rtol=0, atol=0)
    assert np.max(np.abs(x - ref.x)) <= 1e-12 * np.max(np.abs(ref.x))


def _log():
    msgs = []

    def logger(env, name, status, category, message):
        msgs.append((status, message.decode()))

    return msgs, logger


@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
@pytest.mark.parametrize("field, value, bound_text", [("m1", -1.0, "> 0"), ("Ct", float("nan"), "> 0"),
                                                       ("b2", -4.0, "> -3.2"), ("u", 0.1, ">= 0.5")])
def test_bad_parameter_gives_an_fmi_error_naming_the_field(plant, p, kind, field, value, bound_text):
    msgs, logger = _log()
    with pytest.raises(FMICallException) as e:
        _sim(plant, kind, logger=logger, start_values={field: value}, stop_time=0.1, output_interval=0.01)
    assert e.value.status == 3  # fmi2Error
    errors = [m for s, m in msgs if s == 3]
    assert errors, msgs
    if field == "b2":
        bound_text = f"> {-p.a2:.17g}"
    assert any(f"parameter {field} = " in m and bound_text in m for m in errors), errors


def test_step_outside_rk4_region_is_refused(plant):
    msgs, logger = _log()
    # 0.5 s steps: far outside RK4's region for the tyre modes at 90 km/h
    with pytest.raises(FMICallException) as e:
        _sim(plant, "CoSimulation", logger=logger, output_interval=0.5, stop_time=1.0)
    assert e.value.status == 3
    assert any("outside RK4's stability region" in m and "longest stable step" in m for s, m in msgs if s == 3), msgs


def test_export_refusals(tmp_path, p):
    with pytest.raises(hd.ParameterError) as e:
        hd.fmu.export(tmp_path / "a.fmu", params=p, u=0.1)
    assert e.value.field == "u"
    with pytest.raises(hd.ParameterError) as e:
        hd.fmu.export(tmp_path / "a.fmu", params=p, u=20.0, x0=[0.0, 0.0, np.inf, 0.0])
    assert e.value.field == "x0"
    with pytest.raises(ValueError, match="model"):
        hd.fmu.export(tmp_path / "a.fmu", "bicycle", params=p, u=20.0)
    with pytest.raises(TypeError, match="params"):
        hd.fmu.export(tmp_path / "a.fmu", params={"m1": 1.0}, u=20.0)
    assert not (tmp_path / "a.fmu").exists()


def test_command_line(tmp_path, p):
    from hitchdyn.__main__ import main

    pf = tmp_path / "p.toml"
    p.save(pf)
    out = tmp_path / "plant.fmu"
    assert main(["fmu", "--model", "nonlinear", "--params", str(pf), "--out", str(out)]) == 0
    md = fmpy.read_model_description(str(out))
    var = {v.name: v for v in md.modelVariables}
    assert float(var["m2"].start) == p.m2 and float(var["u"].start) == hd.kph(120.0)
    assert main(["fmu", "--out", str(tmp_path / "x.fmu"), "--speed-kph", "1"]) == 2
    assert main(["fmu", "--out", str(tmp_path / "x.zip")]) == 2


@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_bad_input_gives_an_fmi_error_not_a_crash(plant, kind):
    msgs, logger = _log()
    with pytest.raises(FMICallException) as e:
        _sim(plant, kind, logger=logger, start_values={"delta_f": float("nan")}, stop_time=0.1, output_interval=0.01)
    assert e.value.status == 3
    assert any("steer input is not finite" in m for s, m in msgs if s == 3), msgs


def test_debug_logging(plant):
    msgs, logger = _log()
    _sim(plant, "CoSimulation", logger=logger, debug_logging=True, stop_time=0.01, output_interval=0.01)
    assert any(s == 0 and "instantiated: model nonlinear" in m for s, m in msgs), msgs
    quiet, logger = _log()
    _sim(plant, "CoSimulation", logger=logger, stop_time=0.01, output_interval=0.01)
    assert quiet == []


# ---------------------------------------------------------------------------- the controller FMU
# The controller with its estimator (hitchdyn.fmu.export_controller), Co-Simulation, closed on the
# plant FMU by a loop of our own over fmi2DoStep (two FMU2Slave instances), against hitchdyn's own
# loop on measurements (hitchdyn.estimation.simulate_closed_loop_estimated).
from dataclasses import replace  # noqa: E402

from hitchdyn import estimation as est  # noqa: E402

CTL_U = hd.kph(120.0)


@pytest.fixture(scope="module")
def ctl_design():
    # the vehicle of cpp/examples/05_estimated_loop.c: its trailer snakes above about 114 km/h
    p = hd.presets()["rear_loaded"]
    speeds = hd.kph(np.arange(60.0, 141.0, 20.0))
    gains = hd.design_schedule(p, speeds)
    sensors = est.default_sensors(hitch_angle=True)
    # the illustrative gust densities of docs/estimation.md (the CLI's default)
    sched = est.design_schedule(p, speeds, sensors, est.ProcessNoise(200.0, 150.0, 20.0), ("gyro_bias",))
    return p, gains, sensors, sched


@pytest.fixture(scope="module")
def controller_fmu(tmp_path_factory, ctl_design):
    p, gains, _, sched = ctl_design
    path = tmp_path_factory.mktemp("fmu") / "controller.fmu"
    out = hd.fmu.export_controller(path, gains, estimator=sched, params=p)
    assert out == path and path.is_file()
    return path


def test_controller_channels_are_the_estimators():
    assert hd.fmu.CONTROLLER_CHANNELS == est.MEASURED_CHANNELS == est.SENSOR_NAMES[:4]


def test_controller_model_description(controller_fmu, ctl_design):
    p, gains, _, sched = ctl_design
    md = fmpy.read_model_description(str(controller_fmu), validate=True)
    assert md.fmiVersion == "2.0" and md.numberOfContinuousStates == 0 and md.numberOfEventIndicators == 0
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == hd.fmu.CONTROLLER_MODEL_IDENTIFIER
    assert float(md.defaultExperiment.stepSize) == sched.Ts
    var = {v.name: v for v in md.modelVariables}
    for f in FIELDS:
        assert var[f].causality == "parameter" and float(var[f].start) == getattr(p, f), f
    assert (float(var["Ts"].start), var["Ts"].unit) == (sched.Ts, "s")
    assert float(var["max_angle"].start) == hd._core.ACTUATOR_MAX_ANGLE and var["max_rate"].unit == "rad/s"
    for i in range(gains.speeds.size):
        row = [gains.speeds[i], *gains.Kx[i], *gains.Kref[i], gains.Kff[i]]
        names = ["u"] + [f"Kx[{j}]" for j in range(4)] + ["Kref[0]", "Kref[1]", "Kff"]
        assert [float(var[f"gain[{i}].{n}"].start) for n in names] == row  # the schedule, to the bit
        assert var[f"gain[{i}].u"].unit == "m/s"
    assert f"gain[{gains.speeds.size}].u" not in var
    units = dict(zip(hd.fmu.CONTROLLER_CHANNELS, ("rad/s", "m/s2", "rad", "rad/s")))
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    assert [v.name for v in inputs] == [*sched.measurements, *(m + "_valid" for m in sched.measurements), "delta_f",
                                        "delta_r_applied", "u"]
    for m in sched.measurements:
        assert var[m].unit == units[m] and var[m + "_valid"].type == "Boolean"
    assert "trailer_yaw_rate" not in var  # a channel the estimator does not measure is no input
    assert [o.variable.name for o in md.outputs] == ["delta_r", "v_ref", "r_ref", *(s + "_hat" for s in sched.states),
                                                     "controller_status", "estimator_status"]
    assert [var[s + "_hat"].unit for s in sched.states] == ["m/s", "rad/s", "rad/s", "rad", "rad/s"]
    assert var["controller_status"].type == "Integer"


def _slave(path, name, msgs=None):
    """An FMU2Slave initialized at t = 0 and its value references by name. Its callbacks are its own,
    the messages collected in msgs: fmpy's logger proxy has one logger for the process, which a
    simulate_fmu with a logger replaces (and leaves behind when it ends), so the default callbacks
    are not safe to use after one."""
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy
    from ctypes import byref
    from fmpy import calloc, free

    msgs = [] if msgs is None else msgs

    def log(env, inst, status, category, message):
        msgs.append((status, message.decode()))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    md = fmpy.read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate(callbacks=cb)  # kept alive by the slave (s.callbacks)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    return s, {v.name: v.valueReference for v in md.modelVariables}


def _ideal(sensors):
    """The sensor set without errors: every error zero, no latency, the steer and speed sensors at
    the controller's rate (the channels' rates otherwise kept: the hitch angle delivers at 100 Hz)."""
    return replace(sensors, specs={n: replace(s, rate=1000.0 if n in ("front_steer", "speed") else s.rate,
                                              noise_density=0.0, bias=0.0, bias_walk=0.0, quantum=0.0, latency=0,
                                              dropout=0.0) for n, s in sensors.specs.items()})


def _bits(mask, names):
    return [bool((int(mask) >> est.SENSOR_NAMES.index(c)) & 1) for c in names]


def test_controller_closes_the_loop_on_the_plant_fmu_as_hitchdyn_does(tmp_path, controller_fmu, ctl_design):
    p, gains, sensors, sched = ctl_design
    dt, n = sched.Ts, 4000
    t = np.arange(n) * dt
    df = np.where((t >= 0.5) & (t < 1.0), np.radians(1.0), 0.0)  # example 5's jerk of the wheel
    ideal_actuator = hd.control.Actuator(tau=0.0, max_angle=np.inf, max_rate=np.inf)
    ref = est.simulate_closed_loop_estimated(p, CTL_U, gains, est.Sensors(_ideal(sensors), Ts=dt), est.Estimator(sched),
                                             t, df, actuator=ideal_actuator)
    assert ref.plant_status == hd.Status.Ok and ref.x.shape == (n, 4)
    msgs = []
    plant, pv = _slave(hd.fmu.export(tmp_path / "plant.fmu", "nonlinear", params=p, u=CTL_U), "plant", msgs)
    ctl, cv = _slave(controller_fmu, "controller", msgs)
    meas = list(sched.measurements)
    measured = {"yaw_rate": "r", "lateral_acc": "a_y", "hitch_angle": "theta", "trailer_yaw_rate": "r2"}
    X, XH, DR = np.zeros((n, 4)), np.zeros((n, len(sched.states))), np.zeros(n)
    CS, ES = np.zeros(n, int), np.zeros(n, int)
    dr = 0.0
    for k in range(n):
        # the plant measured at t_k: its outputs at the driver's new steer and the last command
        plant.setReal([pv["delta_f"]], [df[k]])
        X[k] = plant.getReal([pv[s] for s in hd.STATE_NAMES])
        ctl.setReal([cv[c] for c in meas], plant.getReal([pv[measured[c]] for c in meas]))
        ctl.setBoolean([cv[c + "_valid"] for c in meas], _bits(ref.valid[k], meas))  # the sensors' timing
        ctl.setReal([cv["delta_f"], cv["delta_r_applied"], cv["u"]], [df[k], dr, CTL_U])
        ctl.doStep(t[k], dt)
        dr = ctl.getReal([cv["delta_r"]])[0]
        CS[k], ES[k] = ctl.getInteger([cv["controller_status"], cv["estimator_status"]])
        XH[k], DR[k] = ctl.getReal([cv[s + "_hat"] for s in sched.states]), dr
        # the controller stepped first, the plant then gets the command at once (Gauss-Seidel)
        plant.setReal([pv["delta_r"]], [dr])
        plant.doStep(t[k], dt)
    for s in (plant, ctl):
        s.terminate()
        s.freeInstance()
    assert np.max(np.abs(ref.x[:, 3])) > 5e-3 and np.max(np.abs(ref.delta_r)) > 5e-3  # not a run of zeros
    # the statuses tick by tick; the command saturates (fmi2Warning), logged once as each run of it begins
    assert np.array_equal(CS, ref.tick_status) and np.array_equal(ES, ref.estimator_status)
    saturated = CS == int(hd.Status.CommandSaturated)
    assert np.any(saturated) and np.all(CS[~saturated] == 0)
    begins = int(saturated[0]) + int(np.sum(saturated[1:] & ~saturated[:-1]))
    assert [s for s, m in msgs] == [1] * begins and all("HD_COMMAND_SATURATED" in m for s, m in msgs), msgs
    # The same C++ code in the same order on both sides (RK4 of the core, the estimator, the
    # controller; ideal sensors return the truth, v_dot + u r, exactly): the runs agree to the bit
    # on linux64. The bound leaves room for a compiler that contracts a product into an FMA in one
    # binary and not in the other (an ulp per operation, damped by the stable loop).
    for got, want in ((X, ref.x), (XH[:, :4], ref.x_hat), (DR, ref.delta_r)):
        assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))


def test_controller_fmu_replays_hitchdyn_measurements(controller_fmu, ctl_design):
    # the default sensors (noise, biases, the hitch angle at 100 Hz one sample late) and actuator:
    # the FMU, fed the measurements of hitchdyn's run, commands what hitchdyn's controller did
    p, gains, sensors, sched = ctl_design
    dt, n = sched.Ts, 3000
    t = np.arange(n) * dt
    df = np.where(t >= 0.3, np.radians(2.0), 0.0)
    ref = est.simulate_closed_loop_estimated(p, CTL_U, gains, est.Sensors(sensors, Ts=dt, seed=7), est.Estimator(sched),
                                             t, df)
    assert ref.plant_status == hd.Status.Ok
    ctl, cv = _slave(controller_fmu, "controller")
    meas = list(sched.measurements)
    col = {c: est.SENSOR_NAMES.index(c) for c in est.SENSOR_NAMES}
    XH, DR = np.zeros((n, 4)), np.zeros(n)
    for k in range(n):
        y = ref.y[k]
        ctl.setReal([cv[c] for c in meas], [y[col[c]] for c in meas])
        ctl.setBoolean([cv[c + "_valid"] for c in meas], _bits(ref.valid[k], meas))
        ctl.setReal([cv["delta_f"], cv["delta_r_applied"], cv["u"]],
                    [y[col["front_steer"]], y[col["rear_steer"]], y[col["speed"]]])
        ctl.doStep(t[k], dt)
        XH[k] = ctl.getReal([cv[s + "_hat"] for s in sched.states[:4]])
        DR[k] = ctl.getReal([cv["delta_r"]])[0]
    ctl.terminate()
    ctl.freeInstance()
    assert np.max(np.abs(ref.x_hat - ref.x)) > 0  # the estimate is of noisy measurements, not the truth
    assert np.max(np.abs(DR)) > 1e-3
    # the same estimator and controller code on the same numbers: equal to the bit on linux64 (bound as above)
    assert np.max(np.abs(XH - ref.x_hat)) <= 1e-12 * np.max(np.abs(ref.x_hat))
    assert np.max(np.abs(DR - ref.delta_r)) <= 1e-12 * np.max(np.abs(ref.delta_r))


def test_controller_step_of_several_samples(controller_fmu, ctl_design):
    # a communication step of 5 Ts runs 5 ticks on the inputs held, the samples new at the first only
    _, gains, _, sched = ctl_design
    a, av = _slave(controller_fmu, "a")
    b, bv = _slave(controller_fmu, "b")
    meas = list(sched.measurements)
    rng = np.random.default_rng(3)
    for k in range(40):
        y = list(rng.normal(scale=[0.02, 0.5, 0.01][:len(meas)]))
        ins = [0.01 * np.sin(k), 0.002 * np.cos(k), CTL_U]
        for s, v in ((a, av), (b, bv)):
            s.setReal([v[c] for c in meas], y)
            s.setBoolean([v[c + "_valid"] for c in meas], [True] * len(meas))
            s.setReal([v["delta_f"], v["delta_r_applied"], v["u"]], ins)
        a.doStep(5 * k * sched.Ts, 5 * sched.Ts)
        for j in range(5):
            if j == 1:
                b.setBoolean([bv[c + "_valid"] for c in meas], [False] * len(meas))
            b.doStep((5 * k + j) * sched.Ts, sched.Ts)
        outs = ["delta_r", "v_ref", "r_ref"] + [s + "_hat" for s in sched.states]
        assert a.getReal([av[o] for o in outs]) == b.getReal([bv[o] for o in outs])
    assert a.getReal([av["theta_hat"]])[0] != 0.0
    for s in (a, b):
        s.terminate()
        s.freeInstance()


@pytest.mark.parametrize("start, words", [
    ({"gain[1].u": hd.kph(60.0)}, ("parameter gain[1].u = 16.666", "HD_INVALID_ARGUMENT", "strictly increasing")),
    ({"gain[0].u": 0.1}, ("parameter gain[0].u = 0.1", "HD_INVALID_SPEED")),
    ({"gain[2].Kx[1]": float("nan")}, ("parameter gain[2].Kx[1] = nan", "HD_INVALID_ARGUMENT", "finite")),
    ({"Ts": 2e-3}, ("parameter Ts = 0.002 s", "HD_INVALID_ARGUMENT", "the estimator's design sample time 0.001 s")),
    ({"Ts": -1.0}, ("parameter Ts = -1 s", "HD_INVALID_TIME_STEP")),
    ({"max_angle": 2.0}, ("parameter max_angle = 2 rad", "HD_INVALID_ARGUMENT", "(0, pi/2)")),
    ({"m1": -1.0}, ("parameter m1 = -1", "HD_INVALID_PARAMETER", "> 0")),
])
def test_controller_bad_setting_gives_an_fmi_error_naming_it(controller_fmu, start, words):
    msgs, logger = _log()
    step = 2e-3 if start.get("Ts") == 2e-3 else 1e-3
    with pytest.raises(FMICallException) as e:
        fmpy.simulate_fmu(str(controller_fmu), start_values=start, stop_time=0.01, output_interval=step, logger=logger)
    assert e.value.status == 3 and e.value.function == "fmi2ExitInitializationMode"
    assert any(all(w in m for w in words) for s, m in msgs if s == 3), msgs


@pytest.mark.parametrize("start, step, words", [
    ({}, 1.5e-3, ("communication step 0.0015 s is not a whole multiple of the sample time Ts = 0.001 s",)),
    ({}, 0.5e-3, ("communication step 0.0005", "is not a whole multiple")),
    ({"u": 5.0}, 1e-3, ("HD_INVALID_SPEED", "u = 5 m/s is outside its design speeds [16.666")),
    ({"delta_f": float("nan")}, 1e-3, ("HD_INVALID_INPUT",)),
])
def test_controller_bad_step_gives_an_fmi_error_naming_it(controller_fmu, start, step, words):
    msgs, logger = _log()
    with pytest.raises(FMICallException) as e:
        fmpy.simulate_fmu(str(controller_fmu), start_values=start, stop_time=0.01, output_interval=step, logger=logger)
    assert e.value.status == 3 and e.value.function == "fmi2DoStep"
    assert any(all(w in m for w in words) for s, m in msgs if s == 3), msgs


def test_controller_warning_is_logged_once_when_it_begins(controller_fmu, ctl_design):
    # a schedule starting above the speed: the controller falls back (a warning), the FMU steps on
    _, gains, _, _ = ctl_design
    msgs, logger = _log()
    res = fmpy.simulate_fmu(str(controller_fmu), start_values={"gain[0].u": float(gains.speeds[0]) + 1e-6},
                            stop_time=0.05, output_interval=1e-3, logger=logger, output=["delta_r", "controller_status"])
    assert np.all(res["controller_status"][1:] == int(hd.Status.FallbackSpeed))
    warnings_ = [m for s, m in msgs if s == 1]
    assert len(warnings_) == 1 and "HD_FALLBACK_SPEED" in warnings_[0], msgs


def test_export_controller_forms(tmp_path, ctl_design):
    p, gains, _, sched = ctl_design
    ctl = hd.Controller(p, gains, Ts=sched.Ts, max_angle=0.05, max_rate=0.3)
    path = hd.fmu.export_controller(tmp_path / "c.fmu", ctl, estimator=est.Estimator(sched, gate=[np.inf] * 4))
    var = {v.name: v for v in fmpy.read_model_description(str(path)).modelVariables}
    assert float(var["max_angle"].start) == 0.05 and float(var["max_rate"].start) == 0.3
    assert float(var["m1"].start) == p.m1
    with zipfile.ZipFile(path) as z:
        res = z.read("resources/hitchdyn_controller.txt").decode()
    assert "gate 4 inf inf inf inf" in res
    # the FMU runs with the gate off (inf read back)
    msgs, logger = _log()
    out = fmpy.simulate_fmu(str(path), stop_time=0.01, output_interval=1e-3, output=["estimator_status"], logger=logger)
    assert msgs == []
    assert np.all(out["estimator_status"] == 0)


def test_export_controller_refusals(tmp_path, ctl_design):
    p, gains, _, sched = ctl_design
    target = tmp_path / "c.fmu"
    with pytest.raises(hd.ParameterError) as e:
        hd.fmu.export_controller(target, gains, estimator=sched, params=p, Ts=2e-3)
    assert e.value.field == "Ts"
    with pytest.raises(TypeError, match="controller"):
        hd.fmu.export_controller(target, gains.Kx, estimator=sched)
    with pytest.raises(TypeError, match="estimator"):
        hd.fmu.export_controller(target, gains, estimator=gains)
    with pytest.raises(TypeError, match="params"):
        hd.fmu.export_controller(target, gains, estimator=sched, params={"m1": 1.0})
    with pytest.raises(TypeError, match="max_angle: a Controller carries its own"):
        hd.fmu.export_controller(target, hd.Controller(p, gains), estimator=sched, max_angle=0.1)
    with pytest.raises(ValueError):
        hd.fmu.export_controller(target, gains, estimator=sched, params=p, max_angle=2.0)
    assert not target.exists()


def test_controller_command_line(tmp_path, ctl_design):
    from hitchdyn.__main__ import main

    p, gains, _, sched = ctl_design
    pf, gf = tmp_path / "p.toml", tmp_path / "g.json"
    p.save(pf)
    gains.save(gf)
    out = tmp_path / "ctl.fmu"
    assert main(["fmu", "--controller", "--out", str(out), "--params", str(pf), "--schedule", str(gf), "--hitch-angle",
                 "--states", "gyro_bias", "--speeds-kph", "60:140:20"]) == 0
    # the same designs as the Python calls: the same start values and resources, to the bit
    ref = hd.fmu.export_controller(tmp_path / "ref.fmu", gains, estimator=sched, params=p)
    with zipfile.ZipFile(out) as a, zipfile.ZipFile(ref) as b:
        assert a.read("resources/hitchdyn_controller.txt") == b.read("resources/hitchdyn_controller.txt")
    md = fmpy.read_model_description(str(out), validate=True)
    assert [v.name for v in md.modelVariables if v.causality == "input"][:3] == list(sched.measurements)
    # without --schedule the full scheme is designed over the estimator's speeds
    assert main(["fmu", "--controller", "--out", str(tmp_path / "d.fmu"), "--params", str(pf)]) == 0
    var = {v.name: v for v in fmpy.read_model_description(str(tmp_path / "d.fmu")).modelVariables}
    assert float(var["gain[0].u"].start) == hd.kph(60.0) and "gain[9].u" in var and "gain[10].u" not in var
    # an option of the other kind is refused, not ignored
    assert main(["fmu", "--controller", "--out", str(tmp_path / "x.fmu"), "--model", "linear"]) == 2
    assert main(["fmu", "--out", str(tmp_path / "x.fmu"), "--hitch-angle"]) == 2
    assert main(["fmu", "--controller", "--out", str(tmp_path / "x.fmu"), "--schedule", str(tmp_path / "none.json")]) == 2
    assert not (tmp_path / "x.fmu").exists()


def test_controller_model_exchange_ticks_at_time_events(controller_fmu, ctl_design):
    # the same inputs through both kinds, by a loop of our own: Model Exchange ticks at the time event
    # it announces (t0 + k Ts), on the inputs of that instant, as Co-Simulation's step from t_k does
    from fmpy.fmi2 import FMU2Model

    _, _, _, sched = ctl_design
    Ts = sched.Ts
    msgs = []
    cs, cv = _slave(controller_fmu, "cs", msgs)
    md = fmpy.read_model_description(str(controller_fmu))
    me = FMU2Model(guid=md.guid, unzipDirectory=fmpy.extract(str(controller_fmu)),
                   modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    me.instantiate(callbacks=cs.callbacks)
    me.setupExperiment(startTime=0.0)
    me.enterInitializationMode()
    me.exitInitializationMode()
    meas = list(sched.measurements)
    outs = [cv[o] for o in ["delta_r", "v_ref", "r_ref"] + [s + "_hat" for s in sched.states]]
    rng = np.random.default_rng(5)
    t_next = 0.0
    for k in range(60):
        t = k * Ts
        y = list(rng.normal(scale=[0.02, 0.5, 0.01][:len(meas)]))
        valid = [bool(v) for v in rng.integers(0, 2, len(meas))]
        ins = [0.01 * np.sin(0.3 * k), 0.002 * np.cos(0.2 * k), CTL_U]
        if k > 0:  # continuous time up to the announced event, then the event
            assert t_next == pytest.approx(t, rel=1e-12, abs=0)
            me.setTime(t_next)
            me.enterEventMode()
        for f, v in ((cs, cv), (me, cv)):
            f.setReal([v[c] for c in meas], y)
            f.setBoolean([v[c + "_valid"] for c in meas], valid)
            f.setReal([v["delta_f"], v["delta_r_applied"], v["u"]], ins)
        cs.doStep(t, Ts)
        # newDiscreteStates: the tick due, the next event one sample on; a second call runs none
        need, term, _, _, defined, t_next = me.newDiscreteStates()
        assert (need, term, defined) == (False, False, True) and t_next == pytest.approx(t + Ts, rel=1e-12)
        assert me.getReal(outs) == cs.getReal(outs)
        assert me.newDiscreteStates()[5] == t_next and me.getReal(outs) == cs.getReal(outs)
        me.enterContinuousTimeMode()
    assert cs.getReal([cv["theta_hat"]])[0] != 0.0
    # an importer that steps past an event is refused, with a log (the gate's rejections of the
    # random measurements before it are warnings)
    assert {st for st, m in msgs} <= {1}
    with pytest.raises(FMICallException):
        me.setTime(t_next + 2 * Ts)
    errors = [m for st, m in msgs if st == 3]
    assert len(errors) == 1 and "passes the time event of the tick at" in errors[0], msgs
    for f in (me, cs):
        f.terminate()
        f.freeInstance()


def test_controller_model_exchange_through_fmpy(controller_fmu, ctl_design):
    # FMPy's own Model Exchange driver (fixed-step Euler, no continuous state) stops at the time events:
    # its result at t_k, recorded after the event, is the tick at t_k, which Co-Simulation's result
    # shows one row later (after the step from t_k)
    _, _, _, sched = ctl_design
    start = {"delta_f": 0.01, "u": CTL_U}
    msgs, logger = _log()
    kw = dict(start_values=start, stop_time=0.2, output_interval=sched.Ts, logger=logger,
              output=["delta_r", "v_ref", "r_hat", "theta_hat"])
    me = fmpy.simulate_fmu(str(controller_fmu), fmi_type="ModelExchange", solver="Euler", step_size=sched.Ts,
                           record_events=False, **kw)
    cs = fmpy.simulate_fmu(str(controller_fmu), fmi_type="CoSimulation", **kw)
    assert me["time"].size == cs["time"].size == 201
    for name in ("delta_r", "v_ref", "r_hat", "theta_hat"):
        assert np.array_equal(me[name][:-1], cs[name][1:]), name
    assert np.max(np.abs(me["delta_r"])) > 1e-4 and np.unique(me["v_ref"]).size > 100  # it ticks every sample
    assert [m for s, m in msgs if s >= 3] == []
