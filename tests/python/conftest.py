"""Shared test setup: the independent reference on sys.path, a headless matplotlib, fixtures."""

import os
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

TESTS = Path(__file__).resolve().parents[1]
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))


def pytest_addoption(parser):
    parser.addoption("--seed", type=int, default=20030303, help="seed of the randomized tests")
    parser.addoption("--count", type=int, default=1000, help="cases of the randomized comparisons")


@pytest.fixture
def seed(request):
    return request.config.getoption("--seed")


@pytest.fixture
def count(request):
    return request.config.getoption("--count")


@pytest.fixture
def rng(seed):
    return np.random.default_rng(seed)


@pytest.fixture
def nominal():
    import hitchdyn

    return hitchdyn.nominal()


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    if "matplotlib.pyplot" in sys.modules:
        import matplotlib.pyplot as plt

        plt.close("all")


@pytest.fixture(scope="session")
def full_study(tmp_path_factory):
    """The whole study on the nominal set, run once per session (its control, estimation and a
    two-trailer robustness part): ``.out`` its directory, ``.findings`` what ``study.run`` returned,
    ``.saved`` every figure it saved (file name -> (Figure, dpi); ``Figure.savefig`` is wrapped)."""
    from types import SimpleNamespace

    import hitchdyn
    from hitchdyn import study

    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    out = tmp_path_factory.mktemp("full_study")
    saved = {}
    original = Figure.savefig

    def record(self, fname, *args, **kwargs):
        saved[str(fname).rsplit("/", 1)[-1]] = (self, kwargs.get("dpi"))
        return original(self, fname, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", record)
        findings, report = study.run(hitchdyn.nominal(), out, progress=lambda done, total: None, robustness=2)
    return SimpleNamespace(out=out, findings=findings, report=report, saved=saved)


@pytest.fixture
def bench_module():
    """Loads a script of bench/ (not a package) as a module: bench_module("run_all.py")."""
    return _load_bench_module


def _load_bench_module(filename: str):
    """A script of bench/ loaded as a module, under the name hd_bench_<stem>."""
    import importlib.util

    path = TESTS.parent / "bench" / filename
    spec = importlib.util.spec_from_file_location(f"hd_bench_{Path(filename).stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
