"""The eigenvalues-only sweeps (sweep(..., what="poles"), grid(..., what="abscissa")) against the full modal
path, and the threaded sweeps' independence of the thread count (bit for bit)."""

import numpy as np
import pytest

import hitchdyn as hd
from hitchdyn import analysis as an


@pytest.mark.parametrize("name,values,u,model", [
    ("u", np.linspace(1.0, 60.0, 3001), None, "linear"),
    ("m2", np.linspace(300.0, 3000.0, 777), 25.0, "linear"),
    ("b2/l2", np.linspace(-0.05, 0.3, 501), 22.0, "linear"),
    ("u", np.linspace(1.0, 60.0, 401), None, "bicycle"),
])
def test_poles_equal_full_modal_path(name, values, u, model):
    p = hd.nominal()
    full = an.sweep(p, name, values, u, model=model, tracking=False)
    poles = an.sweep(p, name, values, u, model=model, what="poles")
    assert poles.labels is None and poles.trailer_share is None
    np.testing.assert_array_equal(poles.status, full.status)
    # the same balancing, the same eigensolver (its Schur iteration is the same without accumulating the
    # transformations), the same order and formulas: the same numbers, bit for bit
    for f in ("eigenvalues", "damping", "natural_frequency", "damped_frequency"):
        np.testing.assert_array_equal(getattr(poles, f), getattr(full, f), err_msg=f)


def test_poles_sweep_threads_bit_identical():
    p = hd.presets()["rear_loaded"]
    speeds = np.linspace(1.0, 70.0, 20001)
    one = an.sweep(p, "u", speeds, what="poles", threads=1)
    for nt in (2, 3, 0):
        other = an.sweep(p, "u", speeds, what="poles", threads=nt)
        for f in ("eigenvalues", "damping", "natural_frequency", "damped_frequency", "status"):
            np.testing.assert_array_equal(getattr(other, f), getattr(one, f), err_msg=f"{f}, threads={nt}")


def test_full_sweep_threads_bit_identical():
    p = hd.nominal()
    vals = np.linspace(400.0, 2500.0, 5000)
    one = an.sweep(p, "m2", vals, 25.0, threads=1)
    two = an.sweep(p, "m2", vals, 25.0, threads=2)
    for f in ("eigenvalues", "damping", "labels", "trailer_share"):
        np.testing.assert_array_equal(getattr(two, f), getattr(one, f), err_msg=f)


def _assert_same_critical_speeds(got, want, rel_tol=1e-10):
    got, want = np.asarray(got), np.asarray(want)
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
    np.testing.assert_array_equal(got[np.isinf(want)], want[np.isinf(want)])
    fin = np.isfinite(want)
    assert np.all(np.abs(got[fin] - want[fin]) <= rel_tol * np.maximum(got[fin], want[fin]) * (1 + 1e-12))


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_abscissa_grid_critical_speed_equals_stability_limit(seed):
    """Random valid parameter sets: the map's critical speed (the Hurwitz test) against
    stability_limit (eigenvalues) at every node, statuses included."""
    rng = np.random.default_rng(seed)
    base = hd.nominal()
    f = {k: float(rng.uniform(0.6, 1.6)) for k in ("m1", "Iz1", "a1", "b1", "c", "m2", "Iz2", "a2", "Cf", "Cr")}
    p = base.replace(**{k: getattr(base, k) * v for k, v in f.items()})
    ct = np.linspace(0.5e5, 2.0e5, 5)
    b2 = np.linspace(-0.6, 0.8, 6)
    g = an.grid(p, "Ct", ct, "b2", b2, 20.0, critical=True, u_max=70.0, what="abscissa", threads=2)
    want = np.empty_like(g.critical_speed)
    for i, c in enumerate(ct):
        for j, b in enumerate(b2):
            want[i, j] = hd.stability_limit(p.replace(Ct=float(c), b2=float(b)), 70.0).speed
    assert np.all(g.status == 0)
    _assert_same_critical_speeds(g.critical_speed, want)
    assert np.isfinite(want).any()


def test_abscissa_grid_equals_full_grid():
    p = hd.nominal()
    m2 = np.linspace(500.0, 3000.0, 9)
    fr = np.linspace(0.0, 0.25, 7)
    full = an.grid(p, "m2", m2, "b2/l2", fr, 25.0, scale_inertia1=True, critical=True, u_max=80.0)
    fast = an.grid(p, "m2", m2, "b2/l2", fr, 25.0, scale_inertia1=True, critical=True, u_max=80.0, what="abscissa")
    assert fast.zeta_trailer is None
    np.testing.assert_array_equal(fast.status, full.status)
    np.testing.assert_array_equal(fast.abscissa, full.abscissa)
    # the full map runs stability_limit per node, the fast one the same search with the Hurwitz test of
    # the characteristic polynomial at each speed: the same speed to the bisection's width (1e-10)
    _assert_same_critical_speeds(fast.critical_speed, full.critical_speed)
    for nt in (1, 2, 5):
        other = an.grid(p, "m2", m2, "b2/l2", fr, 25.0, scale_inertia1=True, critical=True, u_max=80.0,
                        what="abscissa", threads=nt)
        np.testing.assert_array_equal(other.abscissa, fast.abscissa)
        np.testing.assert_array_equal(other.critical_speed, fast.critical_speed)


def test_poles_only_refusals():
    p = hd.nominal()
    sw = an.sweep(p, "u", np.linspace(5, 30, 11), what="poles")
    with pytest.raises(ValueError, match="what='modes'"):
        sw.mode_damping("trailer")
    with pytest.raises(ValueError, match="what='modes'"):
        sw.branch_labels()
    with pytest.raises(ValueError, match="tracking"):
        an.sweep(p, "u", np.linspace(5, 30, 11), what="poles", tracking=True)
    with pytest.raises(ValueError, match="what"):
        an.sweep(p, "u", np.linspace(5, 30, 11), what="vectors")
    with pytest.raises(ValueError, match="what"):
        an.grid(p, "m2", [1000.0], "Ct", [1e5], 20.0, what="poles")
    with pytest.raises(ValueError, match="threads"):
        an.sweep(p, "u", np.linspace(5, 30, 11), what="poles", threads=-1)
    with pytest.raises(ValueError, match="threads"):
        an.grid(p, "m2", [1000.0], "Ct", [1e5], 20.0, what="abscissa", threads=65)
    with pytest.raises(TypeError, match="threads"):
        an.sweep(p, "u", np.linspace(5, 30, 11), what="poles", threads=1.5)
    with pytest.raises(hd.ParameterError, match=r"values\[1\]"):
        an.sweep(p, "m2", [1000.0, -5.0], 20.0, what="poles")
