"""The demo's route comparison on a real root (``grasptk demo --data ROOT``; see :mod:`toolkit.commands.demo`).

Three training routes for every learned model (edge/corner OBBs, grasp OBBs, household detector,
grasp network), side by side:

* ``real``: from scratch on the real fold's train part only (the ``*-finetune.yaml`` recipe
  configs without ``init``);
* ``synth``: pre-trained on synthetic scenes only (``*-synth-pretrain.yaml``), never shown a real
  scene;
* ``synth-real``: the synthetic pre-training fine-tuned on the real fold (``*-finetune.yaml``
  with ``init`` = the pre-training run).

The synthetic pre-training runs once and is shared by every fold. Real label datasets are
converted once (conversion is per scene, it does not depend on the split); each fold gets a
``data.yaml`` whose ``train``/``val``/``test`` are lists of the converted images of that fold's
parts, so the models of fold ``k`` never see its test scenes. Every model is scored only on the
test part of the fold it was trained for (the synthetic-only models on every fold), and the
training-free sources on the same folds; :func:`route_table` gives mean ± std over folds and the
training time of each route.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from toolkit.demo_steps import TRAIN_CONFIGS
from toolkit.io import atomic_write_text

ROUTES = ("real", "synth", "synth-real")
ROUTE_TEXT = {"real": "from scratch on real only", "synth": "synthetic only", "synth-real": "synthetic then real"}

#: model kind -> (synthetic pre-training config, real fine-tuning config); ``objects`` and
#: ``edges``/``grasps`` are converted label datasets, ``grasp-network`` trains on the root itself.
RECIPE = {
    "edges": ("edges-obb-synth-pretrain.yaml", "edges-obb-finetune.yaml"),
    "grasps": ("grasps-obb-synth-pretrain.yaml", "grasps-obb-finetune.yaml"),
    "objects": ("household-detect-synth-pretrain.yaml", "household-detect-finetune.yaml"),
    "grasp-network": ("grasp-network-synth-pretrain.yaml", "grasp-network-finetune.yaml"),
}
LABEL_KINDS = ("edges", "objects", "grasps")
#: the ``real`` route (from scratch on the real fold) trains the fine-tuning recipe without ``init``;
#: a random backbone must learn, not stay frozen, so it gets Ultralytics' from-scratch optimiser
#: settings instead of the fine-tuning's (frozen backbone, AdamW at 1e-4, no warm-up); the epochs
#: and the augmentation stay the recipe's
FROM_SCRATCH = {"freeze": None, "optimizer": "auto", "lr0": 0.01, "warmup_epochs": 3.0}
#: the shipped synth config of the pre-training scenes (default categories and hard classes alike)
SYNTH_PRETRAIN_CONFIG = "synth-pretrain"

#: planner -> the branches of its top-1 grasp that use no feature source at all (the features
#: planner's mask-only rotational search): a scene planned there owes nothing to the model
SOURCE_FREE_BRANCHES = {"features": ("rotational_search",)}

#: the planner/model-source pairs the routes are compared on: (row name, planner, models used,
#: training-free counterpart's source)
ROLES = (
    ("features + edge/corner model", "features", ("edges",), "labeller"),
    ("sbconvnet + grasp OBBs + detector", "sbconvnet", ("grasps", "objects"), "geometric"),
    ("sbconvnet + grasp network", "sbconvnet", ("grasp-network",), "geometric"),
)


@dataclass(frozen=True)
class Trained:
    """One trained and exported model: its kind, route, fold (None: shared by all folds)."""

    kind: str
    route: str
    fold: int | None
    run_dir: Path
    bundle: Path
    train_s: float
    epochs: int = 0
    imgsz: int = 0


def parse_routes(text: str) -> tuple[str, ...]:
    """``"real,synth-real"`` -> the routes in canonical order; ``all`` -> every route.

    Raises:
        UserError: an unknown route name.
    """
    from toolkit.errors import UserError

    names = [t.strip() for t in str(text).split(",") if t.strip()]
    if names == ["all"]:
        return ROUTES
    bad = [n for n in names if n not in ROUTES]
    if bad or not names:
        raise UserError(f"--routes: unknown route {bad[0] if bad else text!r}; valid: all or a list of "
                        f"{', '.join(ROUTES)}")
    return tuple(r for r in ROUTES if r in names)


def parse_models(text: str) -> tuple[str, ...]:
    """``"edges,grasps,objects"`` -> the model kinds of :data:`RECIPE` to train; ``all`` -> every one.

    Raises:
        UserError: an unknown kind.
    """
    from toolkit.errors import UserError

    names = [t.strip() for t in str(text).split(",") if t.strip()]
    if names == ["all"]:
        return tuple(RECIPE)
    bad = [n for n in names if n not in RECIPE]
    if bad or not names:
        raise UserError(f"--models: unknown model {bad[0] if bad else text!r}; valid: all or a list of "
                        f"{', '.join(RECIPE)}")
    return tuple(k for k in RECIPE if k in names)


def fold_dataset(converted: Path, split, fold: int, dest: Path) -> Path:
    """A ``data.yaml`` for one fold over a dataset converted with ``--part all``.

    Args:
        converted: the converted folder (``images/train/<id>.png``, ``labels/train/<id>.txt``,
            ``data.yaml`` with ``names``).
        split: the split (:class:`toolkit.cornell.splits.Split`).
        fold: its fold.
        dest: folder for ``data.yaml`` and the ``{train,val,test}.txt`` image lists.

    Returns:
        The fold's ``data.yaml``. Scenes the conversion skipped are left out of every part.
    """
    names = yaml.safe_load((converted / "data.yaml").read_text(encoding="utf-8"))["names"]
    images = converted.resolve() / "images" / "train"
    doc: dict[str, Any] = {"path": str(dest.resolve())}
    for part in ("train", "val", "test"):
        paths = [images / f"{i}.png" for i in split.part(fold, part)]
        atomic_write_text(dest / f"{part}.txt", "".join(f"{p}\n" for p in paths if p.is_file()))
        doc[part] = f"{part}.txt"
    doc["names"] = names
    return atomic_write_text(dest / "data.yaml", yaml.safe_dump(doc, sort_keys=False))


def _train_label_model(kind: str, config_name: str, data_yaml: Path, project: Path, name: str, init: Path | None,
                       overrides: dict, steps) -> tuple[Path, Path, float, dict]:
    """Train one Ultralytics recipe model and export it: ``(run_dir, bundle, training seconds, config)``."""
    from toolkit.config import load_yaml
    from toolkit.export import export_run
    from toolkit.train import train

    raw = dict(load_yaml(TRAIN_CONFIGS / config_name))
    raw.update({"data": str(data_yaml), "project": str(project), "name": name, "init": str(init) if init else None})
    raw.update(overrides)
    what = f"training {name} ({kind}, {raw['epochs']} epochs, imgsz {raw['imgsz']}"
    t0 = steps.start(what + (f", init {init.name}" if init else ", from scratch") + ")")
    result = train(raw, where=str(TRAIN_CONFIGS / config_name), default_name=name)
    seconds = time.perf_counter() - t0
    steps.done(t0, f"mAP50 (val) {result.metrics.get('map50') or 0.0:.3f} -> {result.run_dir}")
    t1 = steps.start(f"exporting {result.run_dir.name} to ONNX")
    bundle = export_run(result.run_dir, "onnx")
    steps.done(t1, str(bundle))
    return result.run_dir, bundle, seconds, raw


def _train_grasp_network(config_name: str, root: Path, split_path: Path, fold: int, project: Path, name: str,
                         init: Path | None, overrides: dict, steps) -> tuple[Path, Path, float, dict]:
    """Train the grasp network with a recipe config and export it: ``(run_dir, bundle, seconds, config)``."""
    from toolkit.config import load_yaml
    from toolkit.models.grasp_network import export_bundle, train_run

    raw = dict(load_yaml(TRAIN_CONFIGS / config_name))
    raw.update({"data": str(root), "split": str(split_path), "fold": fold, "project": str(project), "name": name,
                "init": str(init) if init else None})
    raw.update(overrides)
    run_dir = project / name
    t0 = steps.start(f"training {name} (grasp network, {raw['protocol']} image, {raw['epochs']} epochs, imgsz "
                     f"{raw['imgsz']}" + (f", init {init.name})" if init else ", from scratch)"))
    m = train_run(raw, run_dir)
    seconds = time.perf_counter() - t0
    steps.done(t0, f"val Cornell accuracy {m['best_val_accuracy']:.3f} (epoch {m['best_epoch']}) -> {run_dir}")
    t1 = steps.start(f"exporting {name} to ONNX")
    bundle = export_bundle(run_dir)
    steps.done(t1, str(bundle))
    return run_dir, bundle, seconds, raw


def _overrides(epochs: int, imgsz: int) -> dict:
    """The demo's ``--epochs``/``--imgsz`` (0: the recipe config's own value)."""
    out: dict[str, Any] = {}
    if epochs:
        out["epochs"] = epochs
    if imgsz:
        out["imgsz"] = imgsz
    return out


def _train_one(kind: str, config_name: str, route: str, fold: int | None, data: Path, root: Path, split_path: Path,
               project: Path, init: Path | None, overrides: dict, steps, failed: list) -> Trained | None:
    """Train one model; a failure is recorded in ``failed`` (and the demo goes on without it)."""
    base = Path(config_name).stem.replace("-finetune", "").replace("-synth-pretrain", "")
    name = f"{base}-{route}" + ("" if fold is None else f"-f{fold}")
    t0 = time.perf_counter()
    try:
        if kind == "grasp-network":
            run_dir, bundle, seconds, raw = _train_grasp_network(config_name, data, split_path, 0 if fold is None else fold,
                                                            project, name, init, overrides, steps)
        else:
            run_dir, bundle, seconds, raw = _train_label_model(kind, config_name, data, project, name, init, overrides,
                                                          steps)
    except Exception as exc:  # reported; the comparison goes on without this model
        failed.append((f"training {name}", f"{type(exc).__name__}: {exc} (after {time.perf_counter() - t0:.0f} s)"))
        steps.skip(f"training {name}", f"{type(exc).__name__}: {exc}")
        return None
    return Trained(kind, route, fold, run_dir, bundle, seconds, int(raw["epochs"]), int(raw["imgsz"]))


def synthetic_root(out: Path, n_scenes: int, seed: int, workers: int, steps, given: str = "") -> Path:
    """The synthetic pre-training scenes: ``given`` (a root) or ``n_scenes`` generated ones, with
    the shipped ``synth-pretrain`` config (every default category and every hard class alike)."""
    if given:
        from toolkit.errors import UserError

        if not Path(given).is_dir():
            raise UserError(f"--synth-data {given}: no such folder")
        return Path(given)
    from toolkit.config import from_dict, load_yaml, packaged_config
    from toolkit.synth import generate_dataset
    from toolkit.synth.config import SynthConfig

    source = packaged_config(SYNTH_PRETRAIN_CONFIG)
    config = from_dict(SynthConfig, load_yaml(source), where=str(source))
    root = out / "synth" / "scenes"
    t0 = steps.start(f"generating {n_scenes} synthetic scenes for pre-training (seed {seed}, "
                     f"configs/{SYNTH_PRETRAIN_CONFIG}.yaml)")
    generate_dataset(root, n_scenes=n_scenes, seed=seed, config=config, workers=workers)
    steps.done(t0, str(root))
    return root


def pretrain(synth: Path, out: Path, opts, steps, failed: list) -> dict[str, Trained]:
    """Convert the synthetic scenes and pre-train every model once (image-wise fold 0 train/val)."""
    from toolkit.cornell.splits import make_image_split, save_split
    from toolkit.data import open_dataset
    from toolkit.labels.dataset import run_conversion

    base = out / "synth"
    split = make_image_split(open_dataset(synth), folds=5, seed=opts.seed, val_fraction=0.1)
    split_path = base / "split.json"
    save_split(split, split_path)
    made: dict[str, Trained] = {}
    for kind in parse_models(opts.models):
        data = synth
        if kind != "grasp-network":
            t0 = steps.start(f"converting synthetic {kind} labels")
            dest = base / "datasets" / kind
            try:
                run_conversion(kind, synth, dest, split=str(split_path), fold=0, part="split", workers=opts.workers)
            except Exception as exc:  # reported; no pre-training for this kind
                failed.append((f"converting synthetic {kind}", f"{type(exc).__name__}: {exc}"))
                steps.skip(f"converting synthetic {kind}", str(exc))
                continue
            steps.done(t0, str(dest))
            data = dest / "data.yaml"
        t = _train_one(kind, RECIPE[kind][0], "synth", None, data, synth, split_path, base / "training", None,
                       _overrides(opts.pretrain_epochs, opts.imgsz), steps, failed)
        if t is not None:
            made[kind] = t
    return made


def convert_real(root: Path, out: Path, workers: int, steps, kinds=LABEL_KINDS) -> dict[str, Path]:
    """Every real scene converted once per label kind (``--part all``); kind -> folder."""
    from toolkit.labels.dataset import run_conversion

    made = {}
    for kind in kinds:
        t0 = steps.start(f"converting real {kind} labels (all scenes; folds select from them)")
        dest = out / "datasets" / "all" / kind
        manifest = run_conversion(kind, root, dest, part="all", workers=workers)
        steps.done(t0, f"{manifest.get('n_scenes', 0)} scenes, {len(manifest.get('skipped', []))} skipped -> {dest}")
        made[kind] = dest
    return made


def train_routes(root: Path, out: Path, split, split_path: Path, folds: list[int], routes: tuple[str, ...], opts,
                 steps) -> tuple[list[Trained], list]:
    """Pre-train once (when a synthetic route is asked for), then train every real route per fold.

    Returns:
        ``(trained models, failed steps as (what, reason))``.
    """
    failed: list = []
    trained: list[Trained] = []
    pre: dict[str, Trained] = {}
    if "synth" in routes or "synth-real" in routes:
        synth = synthetic_root(out, opts.synth_scenes, opts.seed + 1000, opts.workers, steps, opts.synth_data)
        pre = pretrain(synth, out, opts, steps, failed)
        trained += list(pre.values())  # planned only when "synth" is a route; timed for synth-real anyway
    real_routes = [r for r in routes if r != "synth"]
    if not real_routes:
        return trained, failed
    kinds = parse_models(opts.models)
    converted = convert_real(root, out, opts.workers, steps, [k for k in LABEL_KINDS if k in kinds])
    for k in folds:
        data: dict[str, Path] = {kind: fold_dataset(converted[kind], split, k, out / "datasets" / f"fold{k}" / kind)
                                 for kind in converted}
        data["grasp-network"] = root
        for route in real_routes:
            for kind in kinds:
                init, overrides = None, dict(FROM_SCRATCH if kind in LABEL_KINDS else {})
                if route == "synth-real":
                    if kind not in pre:
                        failed.append((f"{kind} {route} fold {k}", "no synthetic pre-training to start from"))
                        continue
                    init, overrides = pre[kind].run_dir, {}
                overrides.update(_overrides(opts.epochs, opts.imgsz))
                t = _train_one(kind, RECIPE[kind][1], route, k, data[kind], root, split_path, out / "training", init,
                               overrides, steps, failed)
                if t is not None:
                    trained.append(t)
    return trained, failed


def route_specs(trained: list[Trained], routes: tuple[str, ...] = ROUTES
                ) -> tuple[list, dict[str, tuple[str, str, tuple[int, ...] | None]]]:
    """RunSpecs for the trained models of ``routes`` and, per run label, ``(role name, route, folds or None)``.

    A fold's models are planned on that fold only; the synthetic-only models on every fold.
    """
    from toolkit.evaluation import RunSpec

    by = {(t.kind, t.route, t.fold): t for t in trained}
    specs, index = [], {}
    keys = sorted({(t.route, t.fold) for t in trained if t.route in routes}, key=lambda rf: (ROUTES.index(rf[0]), -1 if rf[1] is None else rf[1]))
    for route, fold in keys:
        folds = None if fold is None else (fold,)
        for role, planner, kinds, _ in ROLES:
            main = by.get((kinds[0], route, fold))
            if main is None:
                continue
            extra: tuple[str, ...] = ()
            if kinds[0] == "grasp-network":
                extra = ("conf=0",)  # the top-1 peak is scored however low its quality after a few CPU epochs
            elif len(kinds) > 1:
                det = by.get((kinds[1], route, fold))
                if det is None:
                    continue  # the role needs both models of its route
                extra = (f"detector={det.bundle / 'model.onnx'}",)
            spec = RunSpec(planner, f"model:{main.bundle / 'model.onnx'}", extra=extra, folds=folds)
            specs.append(spec)
            index[spec.label] = (role, route, folds)
    return specs, index


def _mode(run: dict) -> dict:
    return run["modes"]["full/exact"] if "full/exact" in run["modes"] else next(iter(run["modes"].values()))


def _fold_accuracies(run: dict, folds: list[int]) -> dict[int, dict]:
    return {int(k): v for k, v in _mode(run)["folds"].items() if int(k) in folds}


def _source_scenes(run: dict) -> int:
    """Scenes whose top-1 grasp came from the run's source: planned, and neither on a source-free
    branch nor from a training-free fallback (:func:`toolkit.evaluation.branch_rates`)."""
    from toolkit.evaluation import is_fallback_branch

    free = SOURCE_FREE_BRANCHES.get(run["planner"], ())
    return sum(v["images"] for b, v in _mode(run).get("per_branch", {}).items()
               if b not in free and not is_fallback_branch(b))


def route_table(metrics: dict, index: dict, trained: list[Trained], folds: list[int]) -> list[dict]:
    """One row per (role, route) plus the training-free counterparts, all on ``folds``.

    Returns:
        Rows ``{"role", "route", "source", "accuracy_mean", "accuracy_std", "folds", "images",
        "per_fold", "train_s", "source_scenes"}`` (``train_s``: seconds of training behind the row's
        models over all folds, the shared pre-training counted once, 0 for training-free sources;
        ``source_scenes``: scenes whose top-1 grasp came from the source, i.e. planned and not by
        a source-free fallback such as the features planner's rotational search).
    """
    from toolkit.evaluation import mean_std

    runs = {r["run"]: r for r in metrics["runs"]}
    rows = []

    def row(role, route, source, per_fold, train_s, source_scenes):
        m, s = mean_std([v["accuracy"] for v in per_fold.values()])
        rows.append({"role": role, "route": route, "source": source, "accuracy_mean": m, "accuracy_std": s,
                     "folds": len(per_fold), "images": sum(v["n_images"] for v in per_fold.values()),
                     "per_fold": {str(k): v["accuracy"] for k, v in sorted(per_fold.items())},
                     "train_s": round(train_s, 1), "source_scenes": source_scenes})

    for role, planner, kinds, free in ROLES:
        base = runs.get(f"{planner}/{free}")
        if base is not None and not any(r["source"] == free and r["role"].startswith(planner) for r in rows):
            row(f"{planner} (training-free)", "none", free, _fold_accuracies(base, folds), 0.0, _source_scenes(base))
        for route in ROUTES:
            per_fold: dict[int, dict] = {}
            from_source = 0
            for label, (r_role, r_route, _) in index.items():
                if r_role == role and r_route == route and label in runs:
                    per_fold.update(_fold_accuracies(runs[label], folds))
                    from_source += _source_scenes(runs[label])
            if not per_fold:
                continue
            train_s = sum(t.train_s for t in trained if t.kind in kinds and (
                t.route == route or (route == "synth-real" and t.route == "synth")) and (t.fold is None or t.fold in folds))
            row(role, route, "model", per_fold, train_s, from_source)
    return rows


def training_note(trained: list[Trained]) -> str:
    """``"pre-training: edges 4 epochs at 256 px, ...; real: ..."``: what the routes trained with."""
    parts = []
    for what, pick in (("synthetic pre-training", lambda t: t.route == "synth"), ("real", lambda t: t.route != "synth")):
        seen = sorted({(t.kind, t.epochs, t.imgsz) for t in trained if pick(t)})
        if seen:
            parts.append(f"{what}: " + ", ".join(f"{k} {e} epochs at {s} px" for k, e, s in seen))
    return "; ".join(parts)


ROUTE_TITLE = "Training routes (object-wise folds, full image, exact IoU, top-1)"
ROUTE_HEADER = ("planner + source", "route", "accuracy (mean ± std over folds)", "folds", "images",
                "top-1 from the source", "training min")
ROUTE_NOTE = ("Top-1 from the source: scenes whose top-1 grasp the source produced (planned, and not by a "
              "source-free fallback: the features planner's rotational search on the mask alone, or its labeller standing "
              "in for a model's poor features; sbconvnet's geometric base, ranked with the model's rectangles by "
              "alignment cost or standing in for them when none is on the object). Training minutes: "
              "every model behind the row, all folds; the synthetic pre-training (shared by every fold) is counted "
              "once, in both synthetic rows. ")


def route_cells(row: dict) -> list[str]:
    """One route-table row as the cells of :data:`ROUTE_HEADER`."""
    route = ROUTE_TEXT.get(row["route"], "training-free")
    src = row["role"] if row["route"] != "none" else f"{row['role']}: {row['source']}"
    return [src, route, f"{100 * row['accuracy_mean']:.1f} % ± {100 * row['accuracy_std']:.1f}", str(row["folds"]),
            str(row["images"]), str(row["source_scenes"]), f"{row['train_s'] / 60:.1f}"]


def route_markdown(rows: list[dict], epochs_note: str) -> str:
    """The route comparison as a Markdown section (for summary.md)."""
    lines = ["", f"## {ROUTE_TITLE}", "", "| " + " | ".join(ROUTE_HEADER) + " |",
             "|" + "---|" * len(ROUTE_HEADER)]
    lines += ["| " + " | ".join(route_cells(r)) + " |" for r in rows]
    lines += ["", ROUTE_NOTE + epochs_note]
    return "\n".join(lines) + "\n"


def route_html(rows: list[dict], epochs_note: str) -> tuple[str, str]:
    """The route comparison as a ``(title, HTML)`` section of ``report.html``."""
    import html

    from toolkit.viz import html as H

    return ROUTE_TITLE, H.table(list(ROUTE_HEADER), [route_cells(r) for r in rows], left=2) + (
        f"<p>{html.escape(ROUTE_NOTE + epochs_note)}</p>")
