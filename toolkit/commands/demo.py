"""``grasptk demo [--quick] [--data ROOT [--split FILE] [--fold K|all] [--routes R]] [--out DIR]``: the toolkit end to end.

What ``make demo`` runs. With no ``--cornell`` it generates a seeded synthetic scene set in the
Cornell layout (the embedded default); then it checks the set (``info``), makes an object-wise
split, converts the label datasets (edges/corners, household objects, grasps), trains the
edge/corner model, the grasp model and the household detector with small CPU configs and exports
them as ONNX bundles (skipped with ``--quick``), runs all four planners with their training-free
sources (and the model sources when models were trained) on the held-out folds, and writes the
evaluation report. ``--split FILE`` (a ``grasptk split`` file, or one written by hand in that
format) fixes which scenes train and which test; the models train on ``--fold K`` (default 0).
Every step prints what it does; a step that cannot run is reported as skipped with the reason,
and the run goes on.

On a given root (``--data ROOT``) the demo runs the training recipe's routes side by side
(:mod:`toolkit.demo_routes`): every model from scratch on the real fold only, on synthetic scenes
only, and synthetic then real (pre-trained once on ``--synth-scenes`` generated scenes, or on
``--synth-data ROOT``, and shared by all folds); ``--fold all`` trains and tests every fold of
the object-wise split (``--fold K``: that fold only). ``--routes none`` keeps the single
from-scratch training of the synthetic default. The route table (mean ± std over folds, training
minutes per route) is appended to ``report/summary.md`` and stored under ``routes`` in
``report/metrics.json``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

from toolkit.config import add_config_args, num, resolve
from toolkit.errors import UserError

HELP = "run the toolkit end to end (synthetic scenes by default) and write the evaluation report"


@dataclass(frozen=True)
class DemoOptions:
    out: str = "eval/demo"
    cornell: str = ""
    scenes: int = num(120, 1, 100_000)
    seed: int = num(0, 0, None)
    folds: int = num(5, 2, 100)
    quick: bool = False
    train: bool = True
    workers: int = num(2, 1, 256)
    epochs: int = num(0, 0, 100_000)  # 0: the training configs' own value
    split: str = ""  # a split file; default: an object-wise split of `folds` folds
    fold: int = num(0, 0, 99)  # the fold the models train on (and are scored on)
    all_folds: bool = False  # --fold all: train and score every fold (route comparison)
    routes: str = "auto"  # all | none | a list of real, synth, synth-real; auto: all with --data, else none
    models: str = "all"  # the route comparison's models: all or a list of edges, grasps, objects, grasp-network
    synth_scenes: int = num(120, 1, 100000)  # synthetic pre-training scenes generated for the routes
    synth_data: str = ""  # an existing synthetic root for the pre-training instead
    pretrain_epochs: int = num(0, 0, 100000)  # 0: the pre-training configs' own value
    imgsz: int = num(0, 0, 4096)  # 0: the recipe configs' own value (route comparison only)


QUICK = {"scenes": 40, "folds": 3, "train": False}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", default=None,
                        help="small run (40 scenes, 3 folds, no training): a smoke test in under 5 minutes")
    parser.add_argument("--data", "--cornell", dest="cornell", metavar="ROOT",
                        help="run on this dataset root (Cornell, synthetic or own-data layout; --cornell "
                             "is an alias) instead of generated synthetic scenes")
    parser.add_argument("--out", help="output folder (default eval/demo)")
    parser.add_argument("--scenes", type=int, help="synthetic scenes to generate (default 120)")
    parser.add_argument("--seed", type=int, help="seed for scenes and split (default 0)")
    parser.add_argument("--workers", type=int, help="processes (default 2)")
    parser.add_argument("--no-train", dest="train", action="store_false", default=None, help="skip training")
    parser.add_argument("--split", help="split file (grasptk split) deciding which scenes train and test")
    parser.add_argument("--fold", help="fold of the split the models train on (default 0), or 'all': "
                                        "train and test every fold (route comparison)")
    parser.add_argument("--routes", help="training routes on a given root: all (default with --data), none, or a "
                                         "list of real, synth, synth-real")
    parser.add_argument("--models", help="models the route comparison trains: all (default) or a list of edges, "
                                         "grasps, objects, grasp-network")
    parser.add_argument("--synth-scenes", dest="synth_scenes", type=int,
                        help="synthetic scenes generated for pre-training (default 120)")
    parser.add_argument("--synth-data", dest="synth_data", metavar="ROOT",
                        help="pre-train on this synthetic root instead of generating one")
    parser.add_argument("--epochs", type=int, help="training epochs (default: the training configs' own)")
    parser.add_argument("--pretrain-epochs", dest="pretrain_epochs", type=int,
                        help="synthetic pre-training epochs (default: the pre-training configs' own)")
    parser.add_argument("--imgsz", type=int, help="training image size of the route comparison (default: the configs')")
    add_config_args(parser)


class Steps:
    """Prints numbered steps with timings and records skipped ones."""

    def __init__(self) -> None:
        self.n = 0
        self.skipped: list[tuple[str, str]] = []
        self.t_start = time.perf_counter()

    def start(self, what: str) -> float:
        self.n += 1
        print(f"[{self.n}] {what} ...", flush=True)
        return time.perf_counter()

    def done(self, t0: float, note: str = "") -> None:
        print(f"    done in {time.perf_counter() - t0:.1f} s{': ' + note if note else ''}", flush=True)

    def skip(self, what: str, reason: str) -> None:
        self.skipped.append((what, reason))
        print(f"    skipped: {reason}", flush=True)


def _scenes(opts: DemoOptions, out: Path, steps: Steps) -> Path:
    if opts.cornell:
        root = Path(opts.cornell)
        if not root.exists():
            raise UserError(f"{root}: no such Cornell root")
        return root
    t0 = steps.start(f"generating {opts.scenes} synthetic Cornell-layout scenes (seed {opts.seed})")
    from toolkit.synth import generate_dataset

    root = out / "scenes"
    generate_dataset(root, n_scenes=opts.scenes, seed=opts.seed, workers=opts.workers)
    steps.done(t0, str(root))
    return root


def run(args: argparse.Namespace) -> int:
    base = dict(QUICK) if args.quick else {}
    fields = {k: getattr(args, k, None) for k in ("out", "cornell", "scenes", "seed", "workers", "train", "quick",
                                                  "split", "routes", "models", "synth_scenes", "synth_data", "epochs",
                                                  "pretrain_epochs", "imgsz")}
    fold = getattr(args, "fold", None)
    if fold is not None:
        if str(fold).strip().lower() == "all":
            fields["all_folds"] = True
        else:
            try:
                fields["fold"] = int(fold)
            except ValueError:
                raise UserError(f"--fold {fold!r}: a fold number or 'all'") from None
    data = {**base, **{k: v for k, v in fields.items() if v is not None}}
    opts = resolve(DemoOptions, argparse.Namespace(config=args.config, overrides=args.overrides), data)
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    steps = Steps()

    root = _scenes(opts, out, steps)

    t0 = steps.start(f"checking {root} (grasptk info)")
    from toolkit.commands.info import format_summary
    from toolkit.cornell.validate import inspect_dataset
    from toolkit.data import open_dataset

    ds = open_dataset(root)
    info = inspect_dataset(ds, decode_images=False)
    print("    " + format_summary(info).replace("\n", "\n    "))
    steps.done(t0)

    from toolkit.cornell.splits import load_split, make_object_split, save_split

    if opts.split:
        t0 = steps.start(f"split from {opts.split}")
        split = load_split(opts.split)
        missing = sorted(set(split.all_ids()) - set(ds.ids))
        if missing:
            raise UserError(f"{opts.split}: {len(missing)} scene(s) not in {root} (e.g. {missing[0]})")
    else:
        t0 = steps.start(f"object-wise {opts.folds}-fold split (seed {opts.seed})")
        split = make_object_split(ds, folds=opts.folds, seed=opts.seed)
    if not 0 <= opts.fold < len(split.folds):
        raise UserError(f"--fold {opts.fold}: the split has folds 0..{len(split.folds) - 1}")
    save_split(split, out / "split.json")
    for line in split.summary_lines():
        print("    " + line)
    steps.done(t0, str(out / "split.json"))

    routes = _routes(opts)
    folds = list(range(len(split.folds)))
    route_index, trained = {}, []
    if routes:
        from toolkit.demo_routes import route_specs, train_routes

        folds = folds if opts.all_folds else [opts.fold]
        trained, failed = train_routes(root, out, split, out / "split.json", folds, routes, opts, steps)
        steps.skipped += failed
        model_specs, route_index = route_specs(trained, routes)
    else:
        from toolkit.demo_steps import convert_and_train

        model_specs = convert_and_train(root, out, split, opts, steps)

    t0 = steps.start(f"planning and scoring all four planners on the held-out folds {folds}")
    from toolkit.commands.bench import format_table
    from toolkit.evaluation import RunSpec, evaluate_planners

    specs = [RunSpec("features", "labeller"), RunSpec("sbconvnet", "geometric"),
             RunSpec("primitives"), RunSpec("cutting_plane")]
    specs += model_specs
    route_doc: dict = {}

    def route_sections(scored: dict) -> list[tuple[str, str]]:
        """The route table, computed once the folds are scored: into report.html, then the rest."""
        from toolkit.demo_routes import route_html

        route_doc.update(_route_doc(scored, route_index, trained, folds, routes, opts, steps))
        return [route_html(route_doc["rows"], route_doc["note"])]

    metrics = evaluate_planners(root, specs, split, folds, out / "report",
                                protocols=("full",), iou_modes=("exact",), workers=opts.workers,
                                report_sections=route_sections if routes else None)
    steps.done(t0)
    if routes:
        _write_routes(out / "report", metrics, route_doc)
    for s in metrics["skipped"]:
        steps.skipped.append((s["run"], s["reason"]))
    print()
    print(format_table(metrics["summary"]) if metrics["summary"] else "no planner could run")
    if steps.skipped:
        print("\nskipped:")
        for what, why in steps.skipped:
            print(f"  {what}: {why}")
    total = time.perf_counter() - steps.t_start
    if routes:
        print("\n" + (out / "report" / "routes.md").read_text(encoding="utf-8"))
    print(f"\nreport: {(out / 'report' / 'report.html').resolve()}")
    print(f"summary: {(out / 'report' / 'summary.md').resolve()}  (demo took {total / 60:.1f} min)")
    return 0


def _routes(opts: DemoOptions) -> tuple[str, ...]:
    """The training routes to compare: none without training, ``auto`` = all with ``--data``."""
    from toolkit.demo_routes import parse_routes

    choice = opts.routes.strip().lower()
    if not opts.train or choice == "none" or (choice == "auto" and not opts.cornell):
        return ()
    return parse_routes("all" if choice == "auto" else choice)


def _route_doc(metrics: dict, index: dict, trained: list, folds: list[int], routes, opts, steps: Steps) -> dict:
    """The route comparison of scored ``metrics``: ``{"rows", "note", "json"}`` (the table rows,
    the training note, the ``routes`` entry of ``metrics.json``)."""
    import resource

    from toolkit.demo_routes import route_table, training_note

    rows = route_table(metrics, index, trained, folds)
    cpu_s = sum(getattr(resource.getrusage(w), f) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
                for f in ("ru_utime", "ru_stime"))
    wall_s = time.perf_counter() - steps.t_start
    synth = opts.synth_data or f"{opts.synth_scenes} generated"
    epochs = (f"Trained with {training_note(trained)}; synthetic scenes: {synth}. "
              f"Demo so far: {wall_s / 60:.1f} min wall, {cpu_s / 60:.1f} min CPU (user + system, all processes).")
    doc = {"routes": list(routes), "folds": folds, "rows": rows,
           "trained": [{"kind": t.kind, "route": t.route, "fold": t.fold, "run_dir": str(t.run_dir),
                        "train_s": round(t.train_s, 1), "epochs": t.epochs, "imgsz": t.imgsz} for t in trained],
           "synth_scenes": None if opts.synth_data else opts.synth_scenes, "synth_data": opts.synth_data,
           "wall_s": round(wall_s, 1), "cpu_s": round(cpu_s, 1),
           "protocol": "full", "iou_mode": "exact", "split_kind": metrics.get("split_kind")}
    return {"rows": rows, "note": epochs, "json": doc}


def _write_routes(report: Path, metrics: dict, route_doc: dict) -> None:
    """The route comparison (:func:`_route_doc`) into ``metrics.json`` (``routes``), ``summary.md``
    and ``routes.md`` (``report.html`` has it already)."""
    from toolkit.demo_routes import route_markdown
    from toolkit.io import atomic_write_json, atomic_write_text

    metrics["routes"] = route_doc["json"]
    md = route_markdown(route_doc["rows"], route_doc["note"])
    atomic_write_json(report / "metrics.json", metrics)
    atomic_write_text(report / "routes.md", md)
    atomic_write_text(report / "summary.md", (report / "summary.md").read_text(encoding="utf-8") + md)
