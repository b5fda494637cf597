"""Name → factory registries, the lab's plugin system.

Modelled on Mitsuba's plugin manager: a plugin is a factory registered under a name and built
from keyword parameters (a dict, XML properties or CLI flags all end up as keywords). One
:class:`Registry` exists per kind of plugin (``layouts``, ``optics``). A registry finds
third-party plugins in three places, the first time a name is looked up:

1. functions registered inline, e.g. in a notebook, with ``@biolab.register_layout("name")``;
2. Python files in a plugin folder's ``<kind>/`` subfolder: the lab's own ``plugins/`` and every
   folder on ``BIOLAB_PLUGIN_PATH`` (``os.pathsep``-separated); importing such a file registers
   what it defines;
3. installed distributions that declare an entry point in the group ``biolab.<kind>``
   (``[project.entry-points."biolab.layouts"] mylayout = "mypkg.layouts:mylayout"``); the entry
   point's name is the plugin name and its object the factory.
"""

from __future__ import annotations

import importlib.util
import inspect
import os
from importlib.metadata import entry_points
from pathlib import Path
from types import ModuleType
from typing import Callable

from .errors import BiolabError
from .resources import plugins_dir

# Plugin files already run, by resolved path and module name: discovery may run again (a test,
# a changed BIOLAB_PLUGIN_PATH) and re-running a file would register new function objects under
# the names it registered before, which the registry refuses. The module name is part of the
# key because the Mitsuba sensor file must run once per variant, under one name per variant.
_imported: dict[tuple[Path, str], ModuleType] = {}


class Registry:
    """Factories of one kind of plugin, registered by name.

    Parameters
    ----------
    kind:
        Plural name of the plugin kind (``"layouts"``); sets the entry-point group
        ``biolab.<kind>`` and the plugin subfolder ``<kind>/``.
    singular:
        Singular used in messages (``"layout"``).
    supplied:
        Parameter names the lab passes itself (not user parameters), e.g. ``("rng",)``.
    """

    def __init__(self, kind: str, singular: str, supplied: tuple[str, ...] = ()):
        self.kind = kind
        self.singular = singular
        self.supplied = frozenset(supplied)
        self._factories: dict[str, Callable] = {}
        self._discovered = False

    def register(self, name: str, factory: Callable | None = None, *, overwrite: bool = False):
        """Register ``factory`` under ``name``; usable as a decorator when ``factory`` is omitted."""

        def add(fn: Callable) -> Callable:
            if not name or not name.replace("_", "").replace("-", "").isalnum():
                raise BiolabError(f"{self.singular} name {name!r} must be letters, digits, '_' or '-'")
            if name in self._factories and self._factories[name] is not fn and not overwrite:
                raise BiolabError(
                    f"a {self.singular} named {name!r} is already registered; "
                    f"pass overwrite=True to replace it")
            self._factories[name] = fn
            return fn

        return add if factory is None else add(factory)

    def names(self) -> list[str]:
        """All known plugin names, sorted (discovers third-party plugins first)."""
        self._discover()
        return sorted(self._factories)

    def get(self, name: str) -> Callable:
        """The factory registered as ``name``; unknown names list the known ones."""
        if name not in self._factories:
            self._discover()
        try:
            return self._factories[name]
        except KeyError:
            raise BiolabError(
                f"unknown {self.singular} {name!r}; known {self.kind}: {', '.join(self.names())}"
            ) from None

    def parameters(self, name: str) -> dict[str, inspect.Parameter]:
        """The keyword parameters a plugin accepts, from its factory's signature."""
        sig = inspect.signature(self.get(name))
        return {k: p for k, p in sig.parameters.items()
                if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and k not in self.supplied}

    def check_parameters(self, name: str, params: dict) -> None:
        """Refuse parameters the plugin does not take, naming the ones it does."""
        known = self.parameters(name)
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise BiolabError(
                f"{self.singular} {name!r} has no parameter {unknown[0]!r}; "
                f"its parameters: {', '.join(known) or 'none'}")

    def _discover(self) -> None:
        if self._discovered:
            return
        self._discovered = True
        for folder in plugin_folders():
            for path in sorted((folder / self.kind).glob("*.py")):
                _import_file(path, f"biolab_plugins.{self.kind}.{path.stem}")
        for ep in entry_points(group=f"biolab.{self.kind}"):
            if ep.name not in self._factories:
                try:
                    self.register(ep.name, ep.load())
                except Exception as exc:  # a broken third-party package must not break the lab
                    raise BiolabError(
                        f"entry point {ep.name!r} in group biolab.{self.kind} failed to load: {exc}"
                    ) from None


def plugin_folders() -> list[Path]:
    """The lab's own plugin folder followed by those on ``BIOLAB_PLUGIN_PATH``."""
    extra = [Path(p) for p in os.environ.get("BIOLAB_PLUGIN_PATH", "").split(os.pathsep) if p]
    return [plugins_dir(), *extra]


def _import_file(path: Path, module_name: str) -> ModuleType:
    key = (path.resolve(), module_name)
    if key in _imported:
        return _imported[key]
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except BiolabError:
        raise
    except Exception as exc:
        raise BiolabError(f"plugin file {path} failed to import: {type(exc).__name__}: {exc}") from None
    _imported[key] = module
    return module
