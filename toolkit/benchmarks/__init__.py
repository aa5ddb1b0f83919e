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
