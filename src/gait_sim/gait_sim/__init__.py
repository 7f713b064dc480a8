"""Simulated walkers with exact ground truth, and the bundled-bag generator (tests and evaluation only)."""
