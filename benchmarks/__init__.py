"""Benchmarks: ``stairloc bench localization`` (and later latency); they print a table and write JSON."""
