"""Throughput benchmarks of vsynth's kernels against their peers (not tests): ``python -m bench``."""
