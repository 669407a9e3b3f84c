"""Simulated devices that speak the real byte protocols over pseudo-terminals."""
