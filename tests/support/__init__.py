"""What the tests share: scenarios, oracles, the service as a process, recordings.

Benchmarks may import from here; nothing here imports benchmarks.
"""
