"""Benchmarks (``stairloc bench ...``): each prints a table and writes JSON."""
