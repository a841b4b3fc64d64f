"""Speed benchmarks: commands that print tables (``python -m benchmarks.<name>``).

Timings never go in the tests.
"""
