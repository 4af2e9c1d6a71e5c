"""Specifications of the pipeline backends (mmots.pipeline.backends): the local pool and Ray give the same
bytes, a killed Ray worker is retried, an interrupted run resumes on either backend."""

import hashlib
import json
import sys

import pytest
from pipeline_stand_ins import calls, stages, tiny

from mmots.pipeline import get_profile, reproduce
from mmots.pipeline.backends import check_backend, get_backend, stage_resources


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def local_table(tmp_path_factory):
    """table2.csv of the tiny profile with stand-in stages on the local backend."""
    out = tmp_path_factory.mktemp("local")
    reproduce(tiny(), out, stages=stages(), progress=False, log=None)
    return (out / "table2.csv").read_bytes()


def test_ray_backend_writes_the_same_table_as_the_local_pool_and_records_its_nodes(
    tmp_path, ray_local, local_table
):
    reproduce(tiny(), tmp_path, stages=stages(), progress=False, log=None, backend="ray")
    assert (tmp_path / "table2.csv").read_bytes() == local_table
    nodes = {s["node"] for s in json.loads((tmp_path / "run.json").read_text())["stages"]}
    assert nodes == {f"ray:{ray_local.get_runtime_context().get_node_id()}"}


def test_a_ray_worker_killed_mid_stage_is_retried_and_the_table_is_unchanged(
    tmp_path, ray_local, local_table
):
    reproduce(tiny(), tmp_path, stages=stages(dt={"kill": True}), progress=False, log=None, backend="ray")
    assert calls(tmp_path, "dt") == 2  # the killed attempt, then the retry that resumed in its .partial
    assert calls(tmp_path, "sac") == calls(tmp_path, "bc") == 1
    assert (tmp_path / "table2.csv").read_bytes() == local_table


@pytest.mark.parametrize(("first", "then"), [("local", "ray"), ("ray", "local")])
def test_an_interrupted_run_resumes_its_finished_stages_on_either_backend(
    tmp_path, ray_local, local_table, first, then
):
    with pytest.raises(RuntimeError, match="dt interrupted"):
        reproduce(tiny(), tmp_path, stages=stages(dt={"fail": True}), progress=False, log=None, backend=first)
    assert (calls(tmp_path, "sac"), calls(tmp_path, "data"), calls(tmp_path, "eval")) == (1, 1, 0)
    reproduce(tiny(), tmp_path, stages=stages(), progress=False, log=None, backend=then)
    assert (calls(tmp_path, "sac"), calls(tmp_path, "data")) == (1, 1)  # reused, not recomputed
    assert (tmp_path / "table2.csv").read_bytes() == local_table


def test_jobs_declare_one_cpu_per_process_and_a_gpu_when_their_stage_asks():
    assert stage_resources({"seed": 0, "options": {}}, {"progress": False}) == (1, 0)
    assert stage_resources({"seed": 0}, {"workers_per_grid": 2}) == (2, 0)
    assert stage_resources({"options": {"device": "cuda:0"}}, {}) == (1, 1)


def test_ray_missing_unknown_backends_and_stray_addresses_fail_at_the_boundary(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    with pytest.raises(ValueError, match=r"pip install -e '\.\[ray\]'"):
        check_backend("ray")
    with pytest.raises(ValueError, match="backend: expected one of local, ray"):
        get_backend("dask")
    with pytest.raises(ValueError, match="address"):
        check_backend("local", "auto")


@pytest.mark.slow
def test_smoke_profile_table2_is_byte_identical_on_local_and_ray(tmp_path, ray_local):
    profile = get_profile("smoke")
    reproduce(profile, tmp_path / "local", progress=False, log=None)
    reproduce(profile, tmp_path / "ray", progress=False, log=None, backend="ray")
    assert _sha(tmp_path / "ray" / "table2.csv") == _sha(tmp_path / "local" / "table2.csv")
