"""Parameter sharing: ONE stable-baselines3 ``SAC`` for every pursuer, through SuperSuit's vector env.

This is the baseline most PettingZoo users would train first (``mmots train-sac --sharing shared``),
against the paper's independent learners (:class:`mmots.marl.MultiAgentSAC`). The PettingZoo env becomes
an SB3 ``VecEnv`` with one sub-environment per pursuer (``supersuit.pettingzoo_env_to_vec_env_v1`` +
``concat_vec_envs_v1(..., base_class="stable_baselines3")``), and SB3's own ``SAC.learn`` trains one actor,
one pair of critics, one entropy coefficient and one replay buffer on the transitions of all pursuers.

```python
from mmots.marl import TrainSACConfig
from mmots.marl.shared import train_shared_sac
train_shared_sac(TrainSACConfig(seed=0, timesteps=100_000), "runs/shared0")   # --sharing shared
```

Decisions (each keeps the comparison with MAISAC on equal terms):

- **Same arena, same budget.** The stage-1 arena of :class:`mmots.marl.TrainSACConfig` (train mode, 2 v 2,
  static evaders flown by the env). ``timesteps`` / ``episodes`` count *joint* environment steps /
  episodes, as for MAISAC; SB3 counts one step per sub-environment, so ``SAC.learn`` gets
  ``timesteps * n_pursuers``.
- **Same update-to-data ratio.** MAISAC's learners each take ``gradient_steps`` per joint step; the
  shared learner takes ``gradient_steps * n_pursuers`` per joint step (one gradient step per transition
  in both, so the same number of gradient steps and the same compute). ``learning_starts`` (joint steps
  of uniform random actions) is likewise multiplied by ``n_pursuers``; ``buffer_size`` and
  ``batch_size`` are used as given (the buffer holds that many transitions of all pursuers together).
- **Seeds.** The SAC is seeded with ``learner_seed(seed, 0)`` and the global generators with ``seed``, as
  MAISAC's first learner; episode ``k`` resets with ``episode_seed(seed, k)``, so the two learners meet the
  same sequence of start states.
- **Outputs.** The same team callbacks as MAISAC (``episodes.csv``, the best policy, checkpoints,
  TensorBoard, progress bar, ``STOP`` file), bridged from SB3's callback hooks. The shared network is saved
  as ``pursuer_0.zip``: ``sac:DIR`` routes ``pursuer_i`` to trained pursuer ``i mod 1 = 0``, so every pursuer
  of a team of any size flies the one network, and collection, stage 2 and evaluation take it unchanged.
  ``manifest.json`` of ``best/`` and ``final/`` lists ``trained_on`` (the pursuers whose transitions trained it).

SuperSuit 3.11.0 behaviour this module handles explicitly (pinned by ``tests/test_marl_shared.py``):

- ``MarkovVectorEnv`` ends an episode only when *every* agent is terminated or truncated, then resets the
  PettingZoo env itself (the last observation goes to ``infos[i]["terminal_observation"]``, which SB3 stores
  as the next observation). An agent that leaves alone fails its assertion unless ``black_death`` is set,
  and ``black_death_v3`` never ends an episode in this release (``STYLE.md``). Train mode has no such agents:
  a collision terminates every agent at once. :class:`SharedPursuersEnv` therefore accepts train mode only
  (``ValueError`` otherwise) and raises ``RuntimeError`` if the pursuers ever end unevenly.
- It does not set ``infos["TimeLimit.truncated"]``, so SB3 would treat the 3000-step time limit as a
  terminal state and stop bootstrapping there. :class:`SharedPursuersEnv` sets it (as MAISAC does) so the
  replay buffer's ``timeouts`` are right.
- ``concat_vec_envs_v1`` steps a ``cloudpickle`` *copy* of the env it is given, and its auto-reset passes no
  seed. :class:`SharedPursuersEnv` chooses each episode's seed itself from its own episode counter, and
  reports each finished episode's tally (every agent's return, captures, collisions) in the first
  pursuer's info under :data:`EPISODE_INFO`; nothing reads the copy's state directly.

Episode ends and checkpoints. SB3's loop is ``on_rollout_start`` -> step -> ``on_step`` -> store the
transition -> ``on_rollout_end`` -> ``train``. The bridge notes an episode end in ``on_step`` and runs the team
callbacks' ``on_episode_end`` at the next ``on_rollout_start`` (or at the end of training): the last
transition is stored and trained on, as in MAISAC. A checkpoint taken there resumes exactly: the SAC rebuilt
on a fresh vector env whose counter starts at the checkpoint's episode resets to the same start state.
A stop (the ``STOP`` file, an ``episodes`` budget, a team callback's ``False``) is honoured at the next step,
which SB3 then does not store.
"""

from __future__ import annotations

import json
import logging
import os
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
from pettingzoo import ParallelEnv
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from mmots._fs import releases_locks
from mmots._util import set_torch_threads
from mmots.marl.callbacks import (
    callback_key,
)
from mmots.marl.checkpoint import (
    latest_checkpoint,
    list_checkpoints,
    load_rng_file,
    purge_tensorboard_from,
    read_manager_json,
    restore_learner,
    verify_checkpoint,
)
from mmots.marl.config import TrainSACConfig
from mmots.marl.manager import (
    DEFAULT_SAC_KWARGS,
    EpisodeRecord,
    MultiAgentSAC,
    RunClock,
    TeamCallback,
    check_budget,
    episode_seed,
    learner_seed,
    merge_sac_kwargs,
)
from mmots.marl.normalize import normalizer_policy_kwargs, scaling_from_space

log = logging.getLogger(__name__)

#: the info key (first pursuer, last step of an episode) holding that episode's tally
EPISODE_INFO = "mmots_episode"
#: the file name of the shared network in ``best/``, ``final/`` and checkpoints (what ``sac:DIR`` routes to)
SHARED_ID = "pursuer_0"
SHARING = ("independent", "shared")


class SharedPursuersEnv(ParallelEnv):
    """A train-mode ``pursuit_evasion_v0`` env seen through its pursuers only, ready for SuperSuit.

    ``possible_agents`` are the pursuers (the evaders stay in the env, flown by its ``evader`` behaviour).
    Episode ``k`` (counted from ``first_episode``) resets with ``episode_seed(seed, k)`` whatever seed
    ``reset`` is given; the counter advances when an episode ends, so extra resets repeat the same start.
    """

    metadata = {"name": "shared_pursuers_v0", "render_modes": []}

    def __init__(self, env: Any, seed: int, first_episode: int = 0):
        mode = getattr(getattr(env, "config", None), "mode", None)
        if mode != "train":
            raise ValueError(
                f"arena.mode: parameter sharing through SuperSuit needs 'train' (every agent ends the "
                f"episode together), got {mode!r}"
            )
        self.env = env
        self.seed = int(seed)
        self.episode = int(first_episode)
        self.possible_agents = [a for a in env.possible_agents if a.startswith("pursuer")]
        self.agents: list[str] = []
        self._tally: dict[str, Any] = {}

    def observation_space(self, agent: str) -> Any:
        return self.env.observation_space(agent)

    def action_space(self, agent: str) -> Any:
        return self.env.action_space(agent)

    @property
    def unwrapped(self) -> Any:  # SuperSuit reads ``render_mode`` from here
        return self

    render_mode = None

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None):
        ep_seed = episode_seed(self.seed, self.episode)
        obs, infos = self.env.reset(seed=ep_seed)
        names = list(self.env.possible_agents)
        self._tally = {
            "episode": self.episode,
            "seed": ep_seed,
            "length": 0,
            "returns": dict.fromkeys(names, 0.0),
            "captures": dict.fromkeys(names, 0),
            "collisions": dict.fromkeys(names, 0),
            "t0": time.perf_counter(),
        }
        self.agents = list(self.possible_agents)
        return {a: obs[a] for a in self.agents}, {a: dict(infos[a]) for a in self.agents}

    def step(self, actions: Mapping[str, Any]):
        obs, rewards, terms, truncs, infos = self.env.step({a: actions[a] for a in self.agents})
        t = self._tally
        t["length"] += 1
        for a, r in rewards.items():
            t["returns"][a] += float(r)
            t["captures"][a] += int(bool(infos.get(a, {}).get("captured", False)))
            t["collisions"][a] += int(bool(infos.get(a, {}).get("collided", False)))
        me = self.possible_agents
        done = [bool(terms.get(a, False) or truncs.get(a, False)) for a in me]
        if any(done) and not all(done):
            raise RuntimeError(
                f"pursuers ended unevenly ({dict(zip(me, done))}): SuperSuit's vector env needs every "
                "agent to end the episode together (train mode guarantees it)"
            )
        out_infos = {a: dict(infos.get(a, {})) for a in me}
        for a in me:
            # SuperSuit 3.11 sets no TimeLimit.truncated: without it SB3 treats the time limit as terminal
            out_infos[a]["TimeLimit.truncated"] = bool(truncs.get(a, False)) and not bool(terms.get(a, False))
        if all(done):
            term = any(bool(terms.get(a, False)) for a in me)
            for a in me:
                out_infos[a]["episode"] = {"r": t["returns"][a], "l": t["length"], "t": 0.0}
            out_infos[me[0]][EPISODE_INFO] = {
                **{k: v for k, v in t.items() if k != "t0"},
                "terminated": term,
                "truncated": not term,
                "wall_s": time.perf_counter() - t["t0"],
            }
            self.episode += 1
            self.agents = []
        return (
            {a: obs[a] for a in me},
            {a: float(rewards.get(a, 0.0)) for a in me},
            {a: bool(terms.get(a, False)) for a in me},
            {a: bool(truncs.get(a, False)) for a in me},
            out_infos,
        )

    def close(self) -> None:
        self.env.close()


class _EpisodeSeeded(VecEnvWrapper):
    """Passes everything through, except ``seed``: SuperSuit 3.11's ``SB3VecEnvWrapper`` forwards it to its
    ``ConcatVecEnv``, which has no ``seed`` (``SAC(seed=...)`` then fails with ``AttributeError``). Episode
    seeds come from :class:`SharedPursuersEnv`, so seeding the vector env is a no-op here."""

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        return self.venv.step_wait()

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        return [None] * self.num_envs


def make_shared_vec_env(env: Any, seed: int, first_episode: int = 0) -> VecEnv:
    """SuperSuit's SB3 vector env over the pursuers of ``env`` (one sub-environment per pursuer)."""
    import supersuit as ss

    markov = ss.pettingzoo_env_to_vec_env_v1(SharedPursuersEnv(env, seed, first_episode))
    with warnings.catch_warnings():  # SB3 warns that the env has no render_mode (it renders nothing)
        warnings.filterwarnings("ignore", message="The `render_mode` attribute is not defined")
        return _EpisodeSeeded(ss.concat_vec_envs_v1(markov, 1, num_cpus=0, base_class="stable_baselines3"))


def shared_sac_kwargs(sac_kwargs: Mapping[str, Any] | None, n_pursuers: int) -> dict[str, Any]:
    """The SB3 ``SAC`` keyword arguments of the shared learner (see the module docstring)."""
    kw = merge_sac_kwargs(DEFAULT_SAC_KWARGS, sac_kwargs)
    tf = kw.get("train_freq", 1)
    if isinstance(tf, (list, tuple)) and tf[1] != "step":
        raise ValueError(f"sac_kwargs.train_freq: a vector env needs steps, not {tf!r}")
    kw["learning_starts"] = int(kw.get("learning_starts", 100)) * n_pursuers
    gs = int(kw.get("gradient_steps", 1))
    kw["gradient_steps"] = gs * n_pursuers if gs > 0 else gs
    return kw


class _Bridge(BaseCallback):
    """SB3 callback that feeds SB3's hooks to the team callbacks of a :class:`SharedSAC`."""

    def __init__(self, owner: SharedSAC):
        super().__init__()
        self.owner = owner

    def _on_rollout_start(self) -> None:
        self.owner._flush()

    def _on_step(self) -> bool:
        return self.owner._on_vec_step(self.locals["dones"], self.locals["infos"])

    def _on_training_end(self) -> None:
        self.owner._flush()


class SharedSAC(RunClock):
    """One SB3 ``SAC`` for all pursuers of a train-mode env, with the manager's team-callback interface.

    The attributes the team callbacks and :func:`mmots.marl.checkpoint.save_checkpoint` read are those
    of :class:`MultiAgentSAC`: ``env`` (the PettingZoo env given, for its agent names), ``learner_ids``
    (the pursuers), ``models`` (``{"pursuer_0": the shared SAC}``), ``num_timesteps`` (joint steps),
    ``num_episodes``, ``seed``, ``team_callbacks``, ``state()``.
    """

    sharing = "shared"

    def __init__(
        self,
        env: Any,
        sac_kwargs: Mapping[str, Any] | None = None,
        seed: int = 0,
        tensorboard_log: str | None = None,
        model: SAC | None = None,
        first_episode: int = 0,
        arena: Any | None = None,
    ):
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
        self.env = env
        self.seed = seed
        self.vec_env = make_shared_vec_env(env, seed, first_episode)
        self.learner_ids: list[str] = [a for a in env.possible_agents if a.startswith("pursuer")]
        self.n = len(self.learner_ids)
        self.sac_kwargs = shared_sac_kwargs(sac_kwargs, self.n)
        if model is None:
            kw = dict(self.sac_kwargs)
            pk = dict(kw.pop("policy_kwargs", {}) or {})
            policy = kw.pop("policy", "MlpPolicy")
            if "features_extractor_class" not in pk:
                pk.update(
                    normalizer_policy_kwargs(*scaling_from_space(self.vec_env.observation_space, arena))
                )
            kw.setdefault("seed", learner_seed(seed, 0))
            model = SAC(policy, self.vec_env, policy_kwargs=pk, device="cpu", **kw)
        self.model = model
        self.models: dict[str, SAC] = {SHARED_ID: model}
        self.tensorboard_log = tensorboard_log
        if tensorboard_log is not None:
            model.set_logger(configure(f"{tensorboard_log}/shared", ["tensorboard"]))
        self.num_timesteps = 0
        self.num_episodes = int(first_episode)
        self._in_episode = False
        self._started = False
        self._pending: EpisodeRecord | None = None
        self._stop = False
        self._episodes_budget: int | None = None
        self.team_callbacks: list[TeamCallback] = []
        self._wall_offset = 0.0
        self._learn_t0: float | None = None
        self._last_record: EpisodeRecord | None = None

    # -- training -------------------------------------------------------------------------------------
    def learn(
        self,
        total_timesteps: int | None = None,
        episodes: int | None = None,
        callbacks: Sequence[TeamCallback] | None = None,
        log_interval: int = 1,
    ) -> SharedSAC:
        """Train to ``total_timesteps`` joint steps or ``episodes`` joint episodes in all (run totals)."""
        check_budget(total_timesteps, episodes)
        fresh = not self._started
        if fresh:
            set_random_seed(self.seed)  # as MultiAgentSAC.learn: one seeding point for SB3's global draws
        self._started = True
        if total_timesteps is not None:
            remaining = total_timesteps - self.num_timesteps
        else:
            assert episodes is not None
            max_steps = int(getattr(getattr(self.env, "config", None), "max_steps", 3000))
            remaining = (episodes - self.num_episodes) * max_steps
        self._episodes_budget = episodes
        self._stop = episodes is not None and self.num_episodes >= episodes
        self.team_callbacks = list(callbacks or [])
        self._learn_t0 = time.perf_counter()
        for tc in self.team_callbacks:
            tc.init_callback(cast(MultiAgentSAC, self))  # duck-typed: the attributes team callbacks read
            tc.on_training_start()
        if remaining > 0 and not self._stop:
            self.model.learn(
                total_timesteps=remaining * self.n,
                callback=_Bridge(self),
                log_interval=log_interval,
                reset_num_timesteps=fresh,
                tb_log_name="shared",
            )
        for tc in self.team_callbacks:
            tc.on_training_end()
        return self

    def _on_vec_step(self, dones: np.ndarray, infos: Sequence[Mapping[str, Any]]) -> bool:
        if self._stop:
            return False  # SB3 does not store this transition
        self._in_episode = True
        self.num_timesteps += 1
        dones = np.asarray(dones, dtype=bool)
        if dones.any():
            tally = infos[0].get(EPISODE_INFO)
            if not dones.all() or tally is None:
                raise RuntimeError(f"dones: every pursuer must end together, got {dones.tolist()}")
            self._pending = EpisodeRecord(
                episode=self.num_episodes,
                length=int(tally["length"]),
                total_reward=float(sum(tally["returns"][a] for a in self.learner_ids)),
                returns=dict(tally["returns"]),
                captures=dict(tally["captures"]),
                collisions=dict(tally["collisions"]),
                num_timesteps=self.num_timesteps,
                seed=int(tally["seed"]),
                terminated=bool(tally["terminated"]),
                truncated=bool(tally["truncated"]),
                wall_s=float(tally["wall_s"]),
            )
        go = True
        for tc in self.team_callbacks:
            go = tc.on_step() is not False and go
        self._stop = not go
        return True

    def _flush(self) -> None:
        """Run the team callbacks' ``on_episode_end`` for an episode that ended on the previous step."""
        record, self._pending = self._pending, None
        if record is None:
            return
        self._last_record = record
        self.num_episodes += 1
        self._in_episode = False
        go = True
        for tc in self.team_callbacks:
            go = tc.on_episode_end(record) is not False and go
        if self._episodes_budget is not None and self.num_episodes >= self._episodes_budget:
            go = False
        self._stop = self._stop or not go

    # -- state ----------------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """Counters and settings as JSON-able data (for checkpoints and manifests)."""
        return {
            "sharing": self.sharing,
            "seed": self.seed,
            "learners": list(self.learner_ids),
            "models": list(self.models),
            "fixed_policies": {},
            "num_timesteps": self.num_timesteps,
            "num_episodes": self.num_episodes,
            "sb3_num_timesteps": int(self.model.num_timesteps),
            "wall_s": round(self.wall_s, 3),
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore counters written by :meth:`state` (the model is restored separately)."""
        if state.get("sharing") != self.sharing:
            raise ValueError(f"sharing: checkpoint has {state.get('sharing')!r}, this run {self.sharing!r}")
        if list(state["learners"]) != self.learner_ids:
            raise ValueError(f"learners: checkpoint has {state['learners']}, this run {self.learner_ids}")
        self.num_timesteps = int(state["num_timesteps"])
        self.num_episodes = int(state["num_episodes"])
        self._wall_offset = float(state.get("wall_s", 0.0))
        self._in_episode = False
        self._started = True

    def predict(self, obs: Mapping[str, np.ndarray], deterministic: bool = True) -> dict[str, np.ndarray]:
        """Actions ``{agent_id: float32 [2]}`` of the shared network for ``{agent_id: [28]}`` observations."""
        return {
            a: np.asarray(self.model.predict(np.asarray(o, dtype=np.float32), deterministic=deterministic)[0])
            for a, o in obs.items()
        }


def load_shared_checkpoint(
    path: str | os.PathLike,
    env: Any,
    tensorboard_log: str | None = None,
    arena: Any | None = None,
    sac_kwargs: Mapping[str, Any] | None = None,
) -> tuple[SharedSAC, dict[str, Any]]:
    """Rebuild the :class:`SharedSAC` saved in checkpoint ``path`` on ``env``; returns ``(run, extra)``.

    The network is built from ``sac_kwargs`` (the run's) and the checkpoint's state put back, nothing
    unpickled (:func:`mmots.marl.checkpoint.restore_learner`).
    """
    path = Path(path)
    verify_checkpoint(path)
    saved = read_manager_json(path)
    state = saved["manager"]
    if state.get("sharing") != SharedSAC.sharing:
        raise ValueError(
            f"sharing: checkpoint {path} is not a shared-SAC run (sharing={state.get('sharing')!r}); "
            "resume it with --sharing independent"
        )
    first = int(state["num_episodes"])
    run = SharedSAC(env, sac_kwargs=sac_kwargs, seed=int(state["seed"]), first_episode=first, arena=arena)
    restore_learner(run.model, path, SHARED_ID)
    if tensorboard_log is not None:
        run.tensorboard_log = tensorboard_log
        run.model.set_logger(configure(f"{tensorboard_log}/shared", ["tensorboard"]))
        purge_tensorboard_from(run.model.logger, run.model.num_timesteps + 1)
    run.load_state(state)
    load_rng_file(cast(MultiAgentSAC, run), path)
    return run, dict(saved.get("extra", {}))


@releases_locks
def train_shared_sac(
    config: TrainSACConfig,
    out_dir: str | os.PathLike,
    resume: bool = False,
    extra_callbacks: Sequence[TeamCallback] = (),
    env: Any | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """:func:`mmots.marl.train_sac` with one shared SAC: the same ``out_dir`` layout and manifest.

    ``learners``, ``fixed_policies`` and ``agent_sac`` must be unset (every pursuer learns, with one
    network); ``resume`` continues from the newest complete checkpoint to the same total budget.
    """
    from mmots.marl.train import (
        STOP_FILE,
        finish_run,
        make_env,
        prepare_out_dir,
        team_callbacks,
        write_run_config,
    )

    # config.json says how the run trained, so that train_sac (and a pipeline stage) resumes it as shared;
    # the checks of learners, fixed_policies and agent_sac are TrainSACConfig's own (sharing='shared')
    config = config.replace(sharing="shared")
    out = Path(out_dir)
    ckroot = out / "checkpoints"
    prepare_out_dir(config, out, resume, overwrite)  # the rules of train_sac's out_dir
    (out / STOP_FILE).unlink(missing_ok=True)
    set_torch_threads(config.torch_threads)
    t0 = time.perf_counter()
    env = make_env(config) if env is None else env
    arena = config.arena_config()
    tb = str(out / "tensorboard")
    team = team_callbacks(config, out, extra_callbacks)
    best_cb, stop_cb = team[1], team[-2]
    resumed_from = None
    if resume and list_checkpoints(ckroot):
        path = latest_checkpoint(ckroot)
        run, extra = load_shared_checkpoint(path, env, tensorboard_log=tb, arena=arena, sac_kwargs=config.sac)
        states = extra.get("callbacks", {})
        for i, cb in enumerate(team):
            cb.load_state_dict(states.get(callback_key(cb, i), {}))
        resumed_from = path.name
        log.info("resumed from %s (episode %d, %d joint steps)", path, run.num_episodes, run.num_timesteps)
    else:
        run = SharedSAC(env, sac_kwargs=config.sac, seed=config.seed, tensorboard_log=tb, arena=arena)
    write_run_config(config, out)
    run.learn(
        total_timesteps=config.timesteps,
        episodes=config.episodes,
        callbacks=team,
        log_interval=config.log_interval,
    )
    extra = {
        "sharing": "shared",
        "models": list(run.models),
        "transitions": run.num_timesteps * run.n,
        "sac_kwargs": json.loads(
            json.dumps(run.sac_kwargs, default=lambda o: getattr(o, "__name__", repr(o)))
        ),
    }
    return finish_run(out, run, best_cb, stop_cb, resumed_from, t0, extra)
