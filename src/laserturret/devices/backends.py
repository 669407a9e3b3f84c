"""Backend registries: a name from config -> the class that implements a device role.

Each role module (``servo_bus``, ``mobile_base``, ``imu``, ``laser``) keeps a mapping
``name -> "module:attribute"`` of its hardware backends; the composition root
(``runtime.compose``) adds the simulated ones. The module is imported only when its
backend is chosen, so the hardware path never loads a simulator and a missing optional
dependency only matters to the backend that needs it (python-can's interface registry).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from laserturret.errors import ConfigError


def resolve_backend(key: str, name: str, backends: Mapping[str, str]) -> Any:
    """The attribute that ``backends[name]`` names, imported now.

    Raises:
        ConfigError: ``name`` is not in ``backends``; the message names ``key`` (the
            dotted config key, e.g. ``servos.backend``) and the known names.
    """
    try:
        target = backends[name]
    except KeyError:
        known = ", ".join(sorted(backends))
        raise ConfigError(f"{key}: unknown backend {name!r} (known: {known})") from None
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)
