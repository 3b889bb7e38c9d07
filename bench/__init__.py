"""Benchmarks of the RMAE core, the twins and the bus against the paper and a naive baseline.

``bench.run.run(Options)`` returns the bench.json document; ``bench.report.table`` prints it.
The command is ``rmae bench`` (cli/bench.py).
"""
