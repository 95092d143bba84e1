"""Benchmark scripts (run them as files: `python benchmarks/<name>.py`); see benchmarks/README.md."""
