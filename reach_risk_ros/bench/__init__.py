"""Benchmarks behind `reach-risk bench AREA` (one module per area)."""
