"""Shared test settings: offline Hugging Face libraries, one torch thread, small arenas."""

import importlib.util
import os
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
    """``load_benchmark("publish_run")``: a script of ``benchmarks/`` imported as a module (not a package)."""

    def load(name: str):
        spec = importlib.util.spec_from_file_location(
            name, Path(__file__).parents[1] / "benchmarks" / f"{name}.py"
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
