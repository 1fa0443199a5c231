"""Speed and method benchmarks (``seattune bench``, ``python -m seattune.benchmarks.<name>``): measured, never asserted in timed tests."""
