"""Benchmarks, one module each (``ibframe bench --list``); the memory-traffic probes of the
coupled benchmark in ``_kernels``."""
