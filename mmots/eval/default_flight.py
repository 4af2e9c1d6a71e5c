"""The shipped flight: ``load_policy("default")``, and what ``mmots evaluate`` flies without ``--policy``.

``default`` is the project's best measured configuration of MAIDT: the team MAIDT of pipeline seed 0 (one
Decision Transformer per team size, ``results/models/maidt-team-seed0``) behind the teammate-aware safety
filter with its obstacle memory, its corner guards and teammates first when no action is admissible
(:class:`mmots.safety.RadarCornersFiltered`: teammates by radar, obstacles by lidar). ``default:1`` and
``default:2`` fly the models of pipeline seeds 1 and 2. It was chosen from ``results/safety/levers.md``
(selection protocol seeds that no Table 2 episode uses): row ``maidt+radar+corners`` against rows ``maidt``
(the bare model), ``maidt+shield`` (the lidar-only collision shield), ``maidt+radar`` (the filter alone)
and ``maidt+radar+memory`` (with memory, without corner guards), where it has the highest clean capture on
the ``flee`` and ``cluttered`` rows; the plain MAIDT (``team:DIR``) and the paper-literal MAIDT
(``dt:DIR``) keep their own columns in Table 2.

The committed models are found under ``results/models/`` of the checkout the package is installed from
(``pip install -e .``); ``MMOTS_MODELS`` names another folder holding ``maidt-team-seed<s>/``. The same
configuration on a model of one's own is ``radar-corners:team:DIR``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from mmots.policy import Policy

#: the environment variable naming the folder that holds ``maidt-team-seed<s>/`` (default: the checkout's)
MODELS_ENV = "MMOTS_MODELS"
#: the pipeline seeds whose default models are committed
DEFAULT_SEEDS = (0, 1, 2)


def models_dir() -> Path:
    """The folder of the committed models: ``$MMOTS_MODELS``, else ``results/models`` beside the package."""
    env = os.environ.get(MODELS_ENV)
    return Path(env) if env else Path(__file__).resolve().parents[2] / "results" / "models"


def default_spec(seed: int = 0) -> str:
    """The ``KIND:PATH`` spec that ``default:SEED`` stands for (checked: the models must be there)."""
    if seed not in DEFAULT_SEEDS:
        raise ValueError(f"default: expected a pipeline seed in {DEFAULT_SEEDS}, got {seed!r}")
    team = models_dir() / f"maidt-team-seed{seed}"
    if not (team / "team.json").is_file():
        raise ValueError(
            f"default: the committed model {team} is missing (install mmots from its checkout with "
            f"`pip install -e .`, or set {MODELS_ENV} to a folder holding maidt-team-seed{seed}/)"
        )
    return f"radar-corners:team:{team}"


class DefaultFlight(Policy):
    """``default[:SEED]``: :func:`default_spec` loaded (see the module docstring)."""

    takes_path = True  # optional: the pipeline seed

    @classmethod
    def from_spec(cls, path: str, **kwargs: Any) -> Policy:
        from mmots.registry import load_policy

        text = path.strip() or "0"
        if not text.isdigit():
            raise ValueError(
                f"default: expected 'default' or 'default:SEED' (SEED in {DEFAULT_SEEDS}), got {path!r}"
            )
        policy = load_policy(default_spec(int(text)), **kwargs)
        policy.name = "default"
        return policy

    def act(self, obs, infos=None):  # pragma: no cover - from_spec returns the filtered team policy
        raise NotImplementedError
