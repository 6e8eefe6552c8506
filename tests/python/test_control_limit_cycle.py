"""L1: the full-state step of Fig. 11 (1 deg at 120 km/h) ends in a limit cycle of the controller's
command rate limit, while the linear sampled loop (plant, actuator lag, 1 kHz hold) is stable.

The claim is checked from the public API where it can be: the sampled loop's poles, the step with
the default controller and actuator, the same step with the rate limit lifted and with an ideal
actuator, and the study's numbers and Fig. 11's caption against those runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hitchdyn as h
from hitchdyn import _control_figs as figs
from hitchdyn import _control_study as cs
from hitchdyn import control as hc

P = h.nominal()
U = h.kph(cs.U_DESIGN_KPH)


@pytest.fixture(scope="module")
def setup():
    return cs.make_setup(P, "default")


@pytest.fixture(scope="module")
def runs(setup):
    return cs.step_runs(P, {s: setup.schedules[s] for s in cs.SCHEMES3}, U)


@pytest.fixture(scope="module")
def lc(setup, runs):
    return cs.limit_cycle(P, setup.schedules, runs, U)


def _step(schedule, max_rate, actuator=None):
    t = np.arange(0.0, 5.0 + 0.5e-3, 1e-3)
    df = np.full_like(t, math.radians(cs.STEP_DEG))
    df[0] = 0.0
    c = hc.Controller(P, schedule, Ts=1e-3, max_rate=max_rate)
    return hc.simulate_closed_loop(P, U, c, t, df, model="nonlinear", actuator=actuator)


def _half_ptp(res, k, t0=3.0, t1=5.0):
    m = (res.t >= t0) & (res.t <= t1)
    return float(np.ptp(res.x[m, k])) / 2.0


def test_the_linear_sampled_loop_of_the_full_state_design_is_stable(setup):
    act = hc.actuator_defaults()
    Kx = setup.schedules["full"].controller(P, Ts=1e-3).gains(U)[0]
    z = np.linalg.eigvals(hc.sampled_loop(P, U, Kx, Ts=1e-3, tau=act["tau"]).closed())
    assert np.max(np.abs(z)) < 1.0
    assert hc.margins(hc.sampled_loop(P, U, Kx, Ts=1e-3, tau=act["tau"])).stable


def test_the_full_state_step_oscillates_at_constant_amplitude_with_the_command_at_the_rate_limit(setup):
    act = hc.actuator_defaults()
    r = _step(setup.schedules["full"], act["max_rate"])
    assert r.plant_status == h.Status.Ok
    a1, a2 = _half_ptp(r, 2, 3.0, 4.0), _half_ptp(r, 2, 4.0, 5.0)
    assert a2 >= 0.9 * a1 and a2 >= 0.1 * float(np.max(np.abs(r.x[:, 2])))
    m = r.t >= 3.0
    steps = np.abs(np.diff(r.delta_r[m]))
    # the command is a triangle wave at the rate limit: nearly every tick moves by max_rate * Ts
    assert np.mean(steps >= (1 - 1e-6) * act["max_rate"] * 1e-3) >= 0.9
    assert np.all(steps <= (1 + 1e-9) * act["max_rate"] * 1e-3)
    # and inside the angle limit: the rate limit alone is active
    assert np.max(np.abs(r.delta_r[m])) < 0.9 * act["max_angle"]
    # the saturation is reported tick by tick
    assert np.mean(r.tick_status[m] == int(h.Status.CommandSaturated)) >= 0.9


def test_lifting_the_rate_limit_or_the_lag_settles_the_same_step(setup):
    act = hc.actuator_defaults()
    cyc = _half_ptp(_step(setup.schedules["full"], act["max_rate"]), 2)
    lifted = _step(setup.schedules["full"], cs.NO_RATE_LIMIT)
    ideal = _step(setup.schedules["full"], act["max_rate"], hc.Actuator.ideal())
    assert _half_ptp(lifted, 2) <= 1e-3 * cyc
    assert _half_ptp(ideal, 2) <= 1e-3 * cyc
    # without the cycle the hitch rate keeps decaying (the trailer pole, -2.5 1/s, takes 0.08 per second)
    assert _half_ptp(lifted, 2, 4.0, 5.0) < 0.5 * _half_ptp(lifted, 2, 3.0, 4.0)


def test_the_study_numbers_are_those_of_the_runs(lc, runs):
    r = runs["full"]
    assert lc["hitch_rate_amplitude_deg_s"] == pytest.approx(math.degrees(_half_ptp(r, 2)), rel=1e-12)
    m = (r.t >= 3.0) & (r.t <= 5.0)
    assert lc["command_min_deg"] == pytest.approx(math.degrees(r.delta_r[m].min()), rel=1e-12)
    assert lc["command_max_deg"] == pytest.approx(math.degrees(r.delta_r[m].max()), rel=1e-12)
    # a triangle between the command's extremes at the rate limit has period 2 (max - min) / rate
    tri = 2.0 * (lc["command_max_deg"] - lc["command_min_deg"]) / lc["rate_limit_deg_s"]
    assert lc["period_s"] == pytest.approx(tri, rel=0.05)
    for s in ("vehicle", "trailer"):
        assert lc[f"hitch_rate_amplitude_{s}_fb_deg_s"] < 0.01 * lc["hitch_rate_amplitude_deg_s"]
    assert cs.limit_cycle_holds(lc)


def test_the_predicate_fails_on_a_step_that_settles(setup, runs):
    # the vehicle-state schedule and its run in the full-state slot: a step that settles
    sch = dict(setup.schedules, full=setup.schedules["vehicle"])
    settled = cs.limit_cycle(P, sch, dict(runs, full=runs["vehicle"]), U)
    assert not cs.limit_cycle_holds(settled)
    assert not cs.finding_limit_cycle(settled).holds


def test_fig11_states_the_limit_cycle_with_its_numbers(lc, runs, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    saved = {}
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: saved.setdefault("fig", self))
    f = cs.finding_limit_cycle(lc)
    figs.fig11(runs, 0.0, cs.U_DESIGN_KPH, cs.STEP_DEG, tmp_path, cycle=f)
    title = saved["fig"]._suptitle.get_text()
    for key, fmt in (("hitch_rate_amplitude_deg_s", ".3g"), ("period_s", ".3g"), ("command_min_deg", ".3g"),
                     ("command_max_deg", ".3g"), ("rate_limit_deg_s", ".3g")):
        assert format(lc[key], fmt) in title, key
    assert "limit cycle" in title and "rate limit" in title
    labels = [t.get_text() for ax in saved["fig"].axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert any("limit cycle" in s for s in labels)


def test_the_actuator_rate_limit_alone_and_a_half_degree_step_do_not_start_the_cycle(setup):
    # what docs/controller.md states beside L1
    act = hc.actuator_defaults()
    cyc = _half_ptp(_step(setup.schedules["full"], act["max_rate"]), 2)
    assert _half_ptp(_step(setup.schedules["full"], cs.NO_RATE_LIMIT, hc.Actuator()), 2) <= 1e-3 * cyc
    t = np.arange(0.0, 5.0 + 0.5e-3, 1e-3)
    df = np.full_like(t, math.radians(0.5))
    df[0] = 0.0
    r = hc.simulate_closed_loop(P, U, hc.Controller(P, setup.schedules["full"], Ts=1e-3), t, df, actuator=hc.Actuator())
    # a 0.5 deg step stays below the amplitude at which the rate limit holds the command: it settles
    assert _half_ptp(r, 2) <= 1e-3 * cyc


def test_a_run_that_ends_before_the_window_is_not_called_a_cycle(setup):
    short = cs.step_runs(P, {s: setup.schedules[s] for s in cs.SCHEMES3}, U, T=2.0)
    lc = cs.limit_cycle(P, setup.schedules, short, U)
    assert math.isnan(lc["hitch_rate_amplitude_deg_s"]) and math.isnan(lc["period_s"])
    assert not cs.limit_cycle_holds(lc)
