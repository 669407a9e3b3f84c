"""Simulators: the device side of the real protocols."""
