"""Shared test settings: offline Hugging Face libraries, one torch thread, small arenas."""

import importlib.util
import os
import sys
from pathlib import Path

import pytest

from mmots._util import set_torch_threads

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

set_torch_threads(1)  # every test module runs with one torch thread (the one place that sets it)


@pytest.fixture
def load_benchmark():
    """``load_benchmark("publish_run")``: a script of ``benchmarks/`` imported as a module (not a package);
    ``load_benchmark("results/clutter/table2_clutter")``: a study's script beside its results."""

    def load(name: str):
        path = Path(__file__).parents[1] / (name if "/" in name else f"benchmarks/{name}")
        name = path.name
        spec = importlib.util.spec_from_file_location(name, path.with_suffix(".py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
        return module

    return load


#: set (to anything but "" or "0") where the Ray tests must run, not be skipped: ``.ci/run`` sets it after it
#: installed the ``ray`` extra, so that a Ray release that fails to install or import fails CI instead of
#: skipping every Ray test
REQUIRE_RAY_ENV = "MMOTS_REQUIRE_RAY"


def require_ray():
    """``import ray``; without it the test is skipped, or fails where :data:`REQUIRE_RAY_ENV` is set."""
    if os.environ.get(REQUIRE_RAY_ENV, "") not in ("", "0"):
        import ray

        return ray
    return pytest.importorskip("ray", reason="the ray extra is not installed (pip install -e '.[ray]')")


#: the fixtures that start or need Ray: a test using one is a slow test (``pytest -m slow``, which CI runs with
#: the ``ray`` extra installed), because starting a Ray instance and its workers is an end-to-end run
RAY_FIXTURES = frozenset({"ray_local", "ray_installed"})


@pytest.hookimpl(tryfirst=True)  # before ``-m 'not slow'`` deselects by marker
def pytest_collection_modifyitems(config, items):
    for item in items:
        if RAY_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True)  # every test: a SIGINT left ignored would be inherited by subprocesses
def keep_sigint():
    """:func:`mmots.cli.interrupted` ignores further Ctrl-C while the process ends: put pytest's handler back."""
    import signal

    before = signal.getsignal(signal.SIGINT)
    yield
    signal.signal(signal.SIGINT, before)


@pytest.fixture(scope="session")
def ray_installed():
    """The ``ray`` module (:func:`require_ray`: skipped without it, failed where it is required)."""
    return require_ray()


@pytest.fixture(scope="session")
def ray_local():
    """One local Ray instance for the whole session (2 CPUs, no dashboard), shut down at the end; skips the
    test when the ``ray`` extra is not installed. Functions of the test modules are sent by value (the Ray
    workers cannot import ``tests/``)."""
    ray = require_ray()
    import sys

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    here = Path(__file__).parent
    for module in list(sys.modules.values()):
        if Path(getattr(module, "__file__", None) or "/").parent == here:
            ray.cloudpickle.register_pickle_by_value(module)
    yield ray
    ray.shutdown()
