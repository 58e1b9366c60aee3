"""Benchmarks (not tests): ``model`` measures parameters, step and act times and memory of the
agents side by side (``etn.bench.model.main``)."""
