"""The Ray backend on the Ray release the ``ray`` extra installs: stages submitted one after another with the
command line's logger (the built-in ``print``), on a local Ray instance started by the test."""

from mmots.pipeline import Profile, reproduce


def test_ray_runs_later_stages_logging_with_print(tmp_path, ray_local, capsys):
    # two seeds of a policy with no training stage: two evaluation stages, the second submitted after the
    # first finished (where Ray 2.61 refused to pickle the driver's print)
    profile = Profile(
        name="test", seeds=(0, 1), policies=("scripted",), capture_distances_m=(6.0,), n_pursuers=(2,),
        episodes=1, eval_max_steps=5, extra_evaders=(), workers=1,
    )  # fmt: skip
    result = reproduce(profile, tmp_path / "out", progress=False, log=print, backend="ray")
    assert len(result.stages) == 2 and not any(r.cached for r in result.stages)
    assert all(r.node.startswith("ray:") for r in result.stages)
    assert "2/2 stages done" in capsys.readouterr().out
    again = reproduce(profile, tmp_path / "out", progress=False, log=None, backend="ray")
    assert all(r.cached for r in again.stages)


def test_the_extras_ray_pin_admits_the_installed_release(ray_installed):
    ray = ray_installed
    from importlib.metadata import requires

    from packaging.requirements import Requirement

    pins = [Requirement(r) for r in requires("mmots") or [] if r.startswith("ray") and "extra" in r]
    assert pins, "mmots declares no ray extra"
    assert all(p.specifier.contains(ray.__version__) for p in pins), (ray.__version__, pins)
