"""The conventions of the ecosystem a newcomer expects: Gymnasium ids, top-level names, examples' --help,
and worker processes started from a script."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(ROOT.glob("examples/*.py"))


def _python(
    code: str, *args: str, cwd: Path | None = None, timeout: float = 120
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd or ROOT
    )


def test_gymnasium_module_prefixed_id_makes_the_env_in_a_fresh_interpreter():
    # Gymnasium's documented form imports the module named before the colon, which registers the id
    proc = _python(
        "import gymnasium as gym\n"
        "env = gym.make('mmots.envs:mmots/PursuitEvasion-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs.shape, env.action_space.shape)\n"
        "game = gym.make('mmots.envs:mmots/PursuitEvasion-v0', agent='pursuer_0', n_pursuers=3, mode='game')\n"
        "print(sorted(game.unwrapped.parallel.possible_agents), game.spec.id)\n"
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "(28,) (2,)"
    assert lines[1] == "['evader_0', 'pursuer_0', 'pursuer_1', 'pursuer_2'] mmots/PursuitEvasion-v0"


def test_top_level_names_import_and_import_mmots_stays_cheap():
    proc = _python(
        "import sys, mmots\n"
        "heavy = sorted(m for m in ('torch', 'transformers', 'datasets', 'pymunk', 'stable_baselines3') "
        "if m in sys.modules)\n"
        "print('heavy', heavy)\n"
        "from mmots import evaluate_grid, load_policy, parallel_env\n"
        "env = parallel_env(n_pursuers=2)\n"
        "print(sorted(env.possible_agents), load_policy('scripted').name, evaluate_grid.__name__)\n"
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "heavy []"
    assert "pursuer_0" in lines[1] and lines[1].endswith("evaluate_grid")


def test_an_unknown_top_level_name_is_an_attribute_error():
    import mmots

    with pytest.raises(AttributeError, match="no_such_name"):
        mmots.no_such_name  # noqa: B018


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_every_example_answers_help_without_running_or_loading_torch(path):
    code = textwrap.dedent(
        f"""
        import runpy, sys
        sys.argv = [{str(path)!r}, "--help"]
        try:
            runpy.run_path(sys.argv[0], run_name="__main__")
        except SystemExit as exc:
            print("exit", exc.code)
        print("torch loaded", "torch" in sys.modules)
        """
    )
    proc = _python(code, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.lstrip().startswith("usage:"), proc.stdout
    assert "exit 0" in proc.stdout and "torch loaded False" in proc.stdout


UNGUARDED = """
from mmots.eval import Grid, Protocol, evaluate_grid
protocol = Protocol(episodes=1, seed=0, max_steps=5)
grid = Grid(capture_distances_m=(6.0, 8.0), n_pursuers=(2,), protocol=protocol)
evaluate_grid("scripted", grid, workers=2, progress=False)
print("finished")
"""


def test_workers_from_a_script_without_a_main_guard_fail_at_once_with_one_line(tmp_path):
    script = tmp_path / "notebook_style.py"
    script.write_text(UNGUARDED)
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("RuntimeError: workers > 1 spawns processes that re-import notebook_style.py")
    assert 'if __name__ == "__main__":' in last
    # it stopped before any worker started: no bootstrapping traceback, no broken pool
    assert "BrokenProcessPool" not in proc.stderr and "bootstrapping" not in proc.stderr
    assert "finished" not in proc.stdout


@pytest.mark.slow
def test_workers_from_a_guarded_script_run_the_grid(tmp_path):
    body = textwrap.indent(UNGUARDED.strip(), "    ")
    script = tmp_path / "guarded.py"
    script.write_text(f'if __name__ == "__main__":\n{body}\n')
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "finished"
