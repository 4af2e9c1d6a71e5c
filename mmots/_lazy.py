"""Lazy package exports (PEP 562): ``from mmots.marl import MultiAgentSAC`` imports only what it names.

A package ``__init__`` lists ``{name: module}`` and sets ``__getattr__ = lazy_exports(__name__, EXPORTS)``,
so that ``import mmots.<package>`` (which every ``mmots ...`` command does to build its parser) pays for
torch, stable-baselines3 or datasets only when a name that needs them is used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(
    package: str, exports: Mapping[str, str], submodules: tuple[str, ...] = ()
) -> Callable[[str], Any]:
    """A module ``__getattr__`` that imports ``exports[name]`` (a module path) on first access of ``name``;
    a name in ``submodules`` is the submodule ``package.name`` itself."""

    def __getattr__(name: str) -> Any:
        if name in submodules:
            return importlib.import_module(f"{package}.{name}")
        if name in exports:
            return getattr(importlib.import_module(exports[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
