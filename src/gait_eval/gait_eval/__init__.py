"""Benchmarks, soak test, relays and fitting evaluation (nothing in the runtime imports this package)."""
