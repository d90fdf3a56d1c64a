"""Performance benchmarks: env steps/s, learner ms per update, whole-run schedules, memory soak, Ray
collection; interleaved A/B timing in :mod:`benchmarks.perf.ab`."""
