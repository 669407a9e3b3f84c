"""Relative localization: pairing dots with rays, the solver, a simulated participant."""
