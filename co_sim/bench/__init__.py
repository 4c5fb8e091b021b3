"""Benchmarks that print numbers (``dmp-cosim bench``); never timed tests."""
