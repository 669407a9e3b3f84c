"""The runtime's controllers run on the same lock-step Kobuki rig as the driver tests."""

from tests.devices.kobuki.conftest import Rig, RigFactory, make_rig

__all__ = ["Rig", "RigFactory", "make_rig"]
