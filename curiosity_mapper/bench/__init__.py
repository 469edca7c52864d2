"""Benchmarks: the throughput figures of ``curiosity-mapper bench ...``."""
