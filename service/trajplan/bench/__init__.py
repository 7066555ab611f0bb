"""Benchmark against peers: `trajplan bench` (api contract)."""
