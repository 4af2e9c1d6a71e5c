"""Specifications of the 3-D backend's refusals: a bad backend spec or a missing mujoco extra is one line.

These run whether or not the extra is installed (tests/test_mujoco.py needs it).
"""

from __future__ import annotations

import sys

import pytest

from mmots.envs.backends import check_backend, parse_backend
from mmots.envs.mujoco import MujocoConfig, require_mujoco


def test_unknown_backend_is_a_one_line_error() -> None:
    with pytest.raises(ValueError, match=r"^backend: unknown backend 'bullet'; known: pymunk, mujoco$"):
        parse_backend("bullet")
    with pytest.raises(ValueError, match=r"backend: expected FIELD=VALUE"):
        parse_backend("mujoco:wind_speed")
    with pytest.raises(ValueError, match=r"'pymunk' takes no settings"):
        parse_backend("pymunk:wind_speed=1")


def test_unknown_or_bad_setting_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"^wind: unknown MujocoConfig field"):
        MujocoConfig.from_settings(parse_backend("mujoco:wind=3")[1])
    with pytest.raises(ValueError, match=r"^wind_speed: "):
        MujocoConfig.from_settings({"wind_speed": -1})
    assert (
        MujocoConfig.from_settings(parse_backend("mujoco:wind_speed=3,tracking=velocity")[1]).wind_speed
        == 3.0
    )


def test_missing_extra_is_a_one_line_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    with pytest.raises(ValueError) as err:
        require_mujoco()
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("backend: 'mujoco' needs the mujoco package")
    assert "pip install 'mmots[mujoco]'" in msg
    with pytest.raises(ValueError, match="pip install 'mmots\\[mujoco\\]'"):
        check_backend("mujoco")


def test_evaluate_refuses_an_unknown_backend_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from mmots.cli import main

    assert main(["evaluate", "--policy", "scripted", "--episodes", "1", "--backend", "bullet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "mmots evaluate: error: backend: unknown backend 'bullet'; known: pymunk, mujoco"
