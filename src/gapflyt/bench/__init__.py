"""Benchmarks that reproduce the paper's tables on seeded simulated scenes."""
