"""Specifications of the registries (mmots.registry): names, lazy entries, plugins, and load_policy."""

import sys

import pytest

from mmots import registry
from mmots.policy import HoverPolicy, Policy
from mmots.registry import Registry, load_policy

BUILT_INS = (
    registry.POLICY_KINDS,
    registry.EVADER_BEHAVIOURS,
    registry.OBSTACLE_LAYOUTS,
    registry.PIPELINE_STAGES,
    registry.PIPELINE_POLICIES,
)


def test_an_unknown_name_raises_value_error_listing_the_known_names():
    reg: Registry[int] = Registry("colour")
    reg.register("red", 1)
    reg.register("blue", 2)
    with pytest.raises(ValueError, match="unknown colour 'green'; known: red, blue"):
        reg.get("green")
    assert "red" in reg and "green" not in reg and reg.names() == ("red", "blue")


def test_a_name_is_registered_once_unless_overwritten():
    reg: Registry[int] = Registry("colour")
    reg.register("red", 1)
    with pytest.raises(ValueError, match="already registered"):
        reg.register("red", 2)
    reg.register("red", 3, overwrite=True)
    assert reg.get("red") == 3
    with pytest.raises(ValueError, match="name"):
        reg.register("bad:name", 4)


def test_a_string_entry_is_imported_on_first_get_only():
    reg: Registry[object] = Registry("thing")
    reg.register("missing", "mmots_no_such_module:thing")  # registering imports nothing
    reg.register("policy", "mmots.policy:HoverPolicy.from_spec")
    assert reg.get("policy") == HoverPolicy.from_spec
    with pytest.raises(ModuleNotFoundError):
        reg.get("missing")


@pytest.mark.parametrize("reg", BUILT_INS, ids=lambda r: r.concept)
def test_every_built_in_entry_resolves(reg):
    for name in reg.names():
        assert reg.get(name) is not None


def test_plugins_named_in_the_environment_are_loaded_once(tmp_path, monkeypatch):
    (tmp_path / "mmots_colour_plugin.py").write_text(
        "from mmots.registry import POLICY_KINDS\n"
        "from mmots.policy import HoverPolicy\n"
        "POLICY_KINDS.register('parked', HoverPolicy)\n"
    )
    monkeypatch.setattr(registry.POLICY_KINDS, "_entries", dict(registry.POLICY_KINDS._entries))
    monkeypatch.setattr(registry, "_loaded", set())
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("MMOTS_PLUGINS", " mmots_colour_plugin ,")
    try:
        assert "parked" in registry.POLICY_KINDS  # a miss loads the plugins
        registry.load_plugins()  # a second load does not register twice
        assert isinstance(load_policy("parked"), HoverPolicy)
    finally:
        sys.modules.pop("mmots_colour_plugin", None)
    monkeypatch.setenv("MMOTS_PLUGINS", "mmots_no_such_plugin")
    with pytest.raises(ValueError, match="MMOTS_PLUGINS.*mmots_no_such_plugin"):
        registry.load_plugins()


def test_load_policy_checks_the_path_against_the_kind():
    assert isinstance(load_policy("hover"), HoverPolicy)
    assert isinstance(load_policy("avoid"), Policy)  # every evader behaviour is a policy kind too
    with pytest.raises(ValueError, match="kind 'sac' needs a path"):
        load_policy("sac")
    with pytest.raises(ValueError, match="kind 'scripted' takes no path"):
        load_policy("scripted:somewhere")
    with pytest.raises(
        ValueError, match="unknown kind 'warp'.*known: scripted, random, hover, scripted-detour, sac, dt, bc"
    ):
        load_policy("warp:drive")
