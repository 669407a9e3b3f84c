"""Simulators: the device side of the real protocols, at the pty or GATT level."""
