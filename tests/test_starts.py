"""The one Fig. 6 start-jitter implementation (mmots.envs.starts) and the protocol's committed starts."""

import hashlib
import json

import numpy as np
import pytest

from mmots.envs import pursuit_evasion_v0
from mmots.envs.starts import FIG6_HEADING, fig6_starts
from mmots.eval.protocol import Protocol

# Protocol(seed=0).episode_specs(4), the episodes every Table 2 result of pipeline seed 0 was flown on: a
# contract of the committed results, exact on any CPU (numpy's PCG64 stream and IEEE additions, nothing that
# vectorises differently).
SEED0_EPISODES = [
    (
        3800422286,
        [
            (278.16393798669105, 79.85181881063171),
            (246.2639845996895, 79.64292104348164),
            (192.33121322932928, 78.70387731416984),
            (215.00806831944678, 81.29531964797661),
            (236.8346022562799, 156.86260879330763),
        ],
    ),
    (
        910026796,
        [
            (278.33410121819037, 80.29117612746161),
            (254.0224961572604, 82.45609251428819),
            (190.54810246079876, 76.71234809219193),
            (222.2102286229171, 85.64395343615459),
            (230.61342516989856, 158.91514173607925),
        ],
    ),
]
#: SHA-256 of ``json.dumps([spec.starts() for spec in specs])`` over all 100 episodes, 4 and 2 pursuers
SEED0_DIGEST = {
    4: "604fa47c933d09eadea792754083e42dcfb401342c07a9c036a3a09af58b1ebf",
    2: "d0e65aadf64c1387417f868480a97b1d63f63cc41b103d0882521f0f3f8c0f59",
}


def test_the_jitter_function_reproduces_the_protocols_committed_starts_for_seed_0():
    for seed, xy in SEED0_EPISODES:
        assert fig6_starts(seed, 4, 1, 5.0) == [(x, y, FIG6_HEADING) for x, y in xy]
    specs = Protocol(seed=0).episode_specs(4)
    assert [s.seed for s in specs[:2]] == [seed for seed, _ in SEED0_EPISODES]
    assert list(specs[0].starts().values()) == fig6_starts(SEED0_EPISODES[0][0], 4, 1, 5.0)


@pytest.mark.parametrize("n_pursuers", [4, 2])
def test_the_protocol_draws_the_committed_starts_of_all_episodes(n_pursuers):
    starts = [s.starts() for s in Protocol(seed=0).episode_specs(n_pursuers)]
    assert hashlib.sha256(json.dumps(starts).encode()).hexdigest() == SEED0_DIGEST[n_pursuers]


def test_a_smaller_team_is_the_first_pursuers_of_the_same_draw():
    four = fig6_starts(7, 4, 1, 5.0)
    assert fig6_starts(7, 2, 1, 5.0) == [*four[:2], four[-1]]
    assert fig6_starts(7, 3, 2, 5.0)[:3] == four[:3]
    assert fig6_starts(7, 2, 1, 0.0) == [
        (280.0, 80.0, FIG6_HEADING),
        (250.0, 80.0, FIG6_HEADING),
        (235.0, 160.0, FIG6_HEADING),
    ]


def test_the_env_starts_where_the_protocol_episode_of_its_reset_seed_does():
    protocol = Protocol(episodes=3, seed=2, start_jitter_m=5.0)
    env = pursuit_evasion_v0.parallel_env(n_pursuers=3, mode="game", start="fig6", start_jitter=5.0)
    for spec in protocol.episode_specs(3):
        _, infos = env.reset(seed=spec.seed)
        for agent, (x, y, heading) in spec.starts().items():
            np.testing.assert_array_equal(infos[agent]["position"], [x, y])
            assert infos[agent]["heading"] == pytest.approx(heading)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"n_pursuers": 5}, "n_pursuers"), ({"n_evaders": 0}, "n_evaders"), ({"jitter_m": -1.0}, "jitter_m")],
)
def test_bad_arguments_raise_naming_the_field(kwargs, field):
    args = {"seed": 0, "n_pursuers": 2, "n_evaders": 1, "jitter_m": 5.0, **kwargs}
    with pytest.raises(ValueError, match=field):
        fig6_starts(**args)
