"""``grasptk bench <name>`` benchmarks: one module per figure family.

A benchmark module exposes ``HELP``, optional ``configure(parser)`` and ``run(args) -> list[dict]``
returning rows (each a flat dict: ``name``, measured values with units in the key such as
``median_ms``, ``target``, ``ok``). :mod:`toolkit.commands.bench` prints them as a table and
writes them to JSON together with machine facts.
"""

BENCHMARKS: dict[str, str] = {
    "metric": "metric",
    "synth": "synth",
    "labels": "labels",
    "predict": "predict",
    "planners": "planners",
    "planners3d": "planners3d",
    "grconvnet": "grconvnet",
    "executor": "executor",
}


def time_calls_ms(fn, repeat: int, warmup: int = 0):
    """``(repeat,)`` float64 wall times in milliseconds of ``fn()``, after ``warmup`` untimed calls
    (the one timing loop every benchmark uses)."""
    import time

    import numpy as np

    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return np.asarray(out, dtype=np.float64)


def median_ms(fn, repeat: int, warmup: int = 0) -> float:
    """Median of :func:`time_calls_ms`."""
    import numpy as np

    return float(np.median(time_calls_ms(fn, repeat, warmup)))
