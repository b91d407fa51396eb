"""Registry of DemoSource factories by name; modules are imported only when a source is used."""

from __future__ import annotations

import importlib

from touchwild.sim.source import SourceFactory

SOURCES: dict[str, str] = {
    "procedural": "touchwild.sim.procedural:make_source",
    "mujoco": "touchwild.sim.world.source:make_source",
}


def get_source_factory(name: str) -> SourceFactory:
    """The factory registered as `name`; raises naming the known sources."""
    if name not in SOURCES:
        raise KeyError(
            f"unknown sim source {name!r}; known: {sorted(SOURCES)} (set sim.source in params.yaml)"
        )
    module_name, attribute = SOURCES[name].split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ImportError(
            f"sim source {name!r} needs {module_name}, which cannot be imported: {error}"
        ) from error
    return getattr(module, attribute)
