"""Synthetic inputs with known content (bags, datasets, report trees) for the tests and the benchmarks.

A first-party package beside `pipeline` and `sim`, so `tests/` and `bench/` import it without path edits;
no pipeline stage imports it.
"""
