"""Planner evaluation over cross-validation folds: plan, score, aggregate, report.

``grasptk eval --planner A,B --cornell ROOT --split S --folds all`` and the demo call
:func:`evaluate_planners`. For every planner/source pair ("run") and every fold it plans the fold's
test scenes, saves the predictions (``<out>/predictions/<run>/fold<k>.jsonl``), and scores them
with :mod:`toolkit.metrics` in every requested protocol and IoU mode. Figures are reported per
fold and as mean and standard deviation over folds (sample std, ddof=1; 0 for one fold).

``metrics.json``: the DESIGN.md keys at the top level (``accuracy``, ``n_images``, ``per_image``,
``iou_mode``) describe the *first* run in its first protocol/IoU mode, pooled over the evaluated
folds; ``runs`` holds every run with per-fold, aggregated, per-object, per-branch and latency
figures, and ``skipped`` every run that could not be made, with the reason.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolkit import __version__
from toolkit.errors import InputFileError, UserError
from toolkit.geometry import GraspArray
from toolkit.io import atomic_write_json, atomic_write_text
from toolkit.metrics import MetricConfig, evaluate
from toolkit.predictions import record_line, write_predictions


@dataclass(frozen=True)
class RunSpec:
    """One planner with one source; ``label`` names it in tables (``features/labeller``)."""

    planner: str
    source: str | None = None
    extra: tuple[str, ...] = ()  # extra --set overrides for this run only
    folds: tuple[int, ...] | None = None  # only these folds (a model trained on one fold's train part)

    @property
    def label(self) -> str:
        if not self.source:
            return self.planner
        src = self.source
        if src.startswith(("model:", "detector:")):
            kind, path = src.split(":", 1)
            src = f"{kind}:{Path(path).parent.parent.name if Path(path).name in ('model.onnx', 'best.pt') else Path(path).stem}"
        return f"{self.planner}/{src}"


@dataclass
class RunResult:
    spec: RunSpec
    folds: dict[int, dict[str, Any]] = field(default_factory=dict)  # fold -> {"ids", "plans"}


def parse_run_specs(planners: str, sources: Sequence[str] | None = None) -> list[RunSpec]:
    """``"features,sbconvnet"`` and ``["features=labeller", "sbconvnet=model:x.onnx"]`` -> specs.

    A planner with several ``--source`` entries gives one run per source; a planner without one
    runs with its default source.
    """
    from toolkit.planners import PLANNERS

    names = [n.strip() for n in planners.split(",") if n.strip()]
    if not names:
        raise UserError("--planner needs at least one planner name")
    bad = [n for n in names if n not in PLANNERS]
    if bad:
        raise UserError(f"unknown planner {bad[0]!r}; valid: {', '.join(PLANNERS)}")
    by_planner: dict[str, list[str]] = {}
    for s in sources or []:
        if "=" not in s:
            raise UserError(f"--source {s!r}: expected PLANNER=SOURCE (e.g. features=labeller)")
        p, src = s.split("=", 1)
        by_planner.setdefault(p.strip(), []).append(src.strip())
    unknown = set(by_planner) - set(names)
    if unknown:
        raise UserError(f"--source names planner(s) not in --planner: {', '.join(sorted(unknown))}")
    specs = []
    for n in names:
        for src in by_planner.get(n, [None]):
            specs.append(RunSpec(n, src))
    return specs


def _missing_model(config) -> str | None:
    """Reason a run cannot run (a model file its config names is missing or cannot be loaded:
    :func:`toolkit.planners.run.check_models`), else None."""
    from toolkit.planners.run import check_models

    try:
        check_models(config)
    except UserError as exc:
        return str(exc)
    return None


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def latency_summary(plans: dict[str, Any]) -> dict[str, dict[str, float | None]]:
    """Per stage: median and p95 over scenes of ``timing_ms`` (ms)."""
    stages: dict[str, list[float]] = {}
    for r in plans.values():
        for k, v in r.timing_ms.items():
            stages.setdefault(k, []).append(float(v))
    return {k: {"median_ms": _percentile(v, 50), "p95_ms": _percentile(v, 95), "n": len(v)} for k, v in stages.items()}


def mean_std(values: list[float]) -> tuple[float, float]:
    if not values:
        return 0.0, 0.0
    m = float(np.mean(values))
    s = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
    return m, s


def predictions_of(plans: dict[str, Any]) -> dict[str, GraspArray]:
    return {i: GraspArray.from_grasps(r.grasps) for i, r in plans.items()}


FALLBACK_MARK = " (fallback: "


def fallback_branch(branch: str, fallback: str) -> str:
    """The ``per_branch`` key of a grasp from a planner's training-free fallback."""
    return f"{branch}{FALLBACK_MARK}{fallback})"


def is_fallback_branch(key: str) -> bool:
    """Whether a ``per_branch`` key (:func:`branch_rates`) counts a fallback's grasps."""
    return FALLBACK_MARK in key


def branch_rates(plans: dict[str, Any], verdicts: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Success rate per planner branch of the top-1 grasp (planners that report ``branch``); a grasp
    from a planner's training-free fallback (extra ``fallback``, e.g. the features planner's
    labeller standing in for a model's poor features) counts under ``"BRANCH (fallback: NAME)"``."""
    out: dict[str, list[bool]] = {}
    for i, r in plans.items():
        if not r.grasps or i not in verdicts:
            continue
        order = np.argsort([-g.score for g in r.grasps], kind="stable")
        extra = r.extras[int(order[0])] if len(r.extras) > int(order[0]) else {}
        b = extra.get("branch") or extra.get("kind") or extra.get("grasp_type")
        if b and extra.get("fallback"):
            b = fallback_branch(b, extra["fallback"])
        if b:
            out.setdefault(str(b), []).append(bool(verdicts[i].success))
    return {b: {"images": len(v), "accuracy": float(np.mean(v))} for b, v in sorted(out.items())}


def object_breakdown(verdicts: dict[str, Any], objects: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """Accuracy per object id (with its category) when ``z.txt`` gives object ids."""
    if not objects:
        return {}
    groups: dict[str, list[bool]] = {}
    cats: dict[str, str] = {}
    for i, v in verdicts.items():
        o = objects.get(i)
        if o is None:
            continue
        key = str(o.object_id)
        cats[key] = o.category
        groups.setdefault(key, []).append(bool(v.success))
    return {k: {"category": cats[k], "images": len(v), "accuracy": float(np.mean(v))}
            for k, v in sorted(groups.items(), key=lambda kv: int(kv[0]) if kv[0].isdigit() else 0)}


def evaluate_planners(root: str | Path, specs: Sequence[RunSpec], split, folds: Sequence[int], out_dir: str | Path,
                      protocols: Sequence[str] = ("full",), iou_modes: Sequence[str] = ("exact",),
                      overrides: Sequence[str] = (), workers: int = 1, progress: bool = True,
                      part: str = "test", top_k: int = 1, metric_overrides: dict | None = None,
                      config_file: str | None = None, configs: dict | None = None,
                      executor=None, report_sections=None) -> dict[str, Any]:
    """Plan and score ``specs`` on ``folds`` of ``split``; write predictions, metrics.json,
    summary.md and report.html under ``out_dir``; return the metrics dict.

    Each run's planner config comes from :func:`toolkit.planners.run.planner_config`, as for
    ``grasptk plan``: the ``<planner>:`` section of ``config_file`` or else the shipped default
    (a file without sections is one planner's flat config, as ``plan --config`` takes; it
    needs exactly one planner),
    the run's source, then ``overrides`` (``--set``; ``<planner>.key=v`` for one planner only) and
    the run's own extras (:func:`resolve_run_configs`; ``configs`` passes them pre-resolved).
    A config error is a UserError (exit 2) raised before anything is planned; a run whose model
    file is missing or cannot be loaded is skipped with the reason.

    ``executor`` (a :class:`toolkit.executor.ExecutorSpec`) runs the planning; the default is a
    local pool of ``workers`` processes (``with toolkit.executor.session(executor):`` around this
    call keeps one Ray connection for every planner and fold). ``report_sections``, when given,
    is called with the scored metrics and returns ``(title, HTML)`` sections that report.html
    shows after its summary (the demo's route table)."""
    from toolkit.data import open_dataset
    from toolkit.planners.run import plan_scenes

    root = Path(root)
    out = Path(out_dir)
    ds = open_dataset(root)
    truth = SceneTruth(ds)
    gt = truth.corners

    combos = [(p, m) for p in protocols for m in iou_modes]
    if configs is None:
        configs = resolve_run_configs(specs, config_file, overrides)
    runs_json, skipped, run_results = [], [], []
    for spec in specs:
        cfg = configs[spec]
        reason = _missing_model(cfg)
        if reason is not None:
            skipped.append({"run": spec.label, "planner": spec.planner, "source": spec.source, "reason": reason})
            continue
        rr = RunResult(spec)
        for k in (spec.folds if spec.folds is not None else folds):
            ids = split.part(k, part)
            if not ids:
                raise UserError(f"fold {k} part {part!r} of the split is empty")
            t0 = time.perf_counter()
            plans = plan_scenes(spec.planner, root, ids, cfg, workers=workers, progress=progress,
                                desc=f"{spec.label} fold {k}", executor=executor)
            wall = time.perf_counter() - t0
            lines = [record_line(r.to_record(i)) for i, r in plans.items()]
            pred_path = out / "predictions" / spec.label.replace("/", "__").replace(":", "-") / f"fold{k}.jsonl"
            write_predictions(pred_path, lines)
            rr.folds[k] = {"ids": ids, "plans": plans, "wall_s": wall, "predictions_file": str(pred_path)}
        run_results.append(rr)
        runs_json.append(_score_run(rr, combos, truth, ds.objects, top_k, metric_overrides or {}))
    metrics = _assemble(runs_json, skipped, root, split, folds, part, combos,
                        _metric_config(combos[0][0], combos[0][1], top_k, metric_overrides or {}))
    metrics["unreadable_ground_truth"] = dict(sorted(truth.unreadable.items()))
    atomic_write_json(out / "metrics.json", metrics)
    atomic_write_text(out / "summary.md", summary_markdown(metrics))
    from toolkit.report import write_evaluation_report

    write_evaluation_report(out, metrics, [_report_run(rr, combos[0], truth, top_k, metric_overrides or {})
                                           for rr in run_results],
                            gt, lambda i: ds.scene(i).rgb(),
                            extra_sections=report_sections(metrics) if report_sections else ())
    return metrics


def resolve_run_configs(specs: Sequence[RunSpec], config_file: str | None = None,
                        overrides: Sequence[str] = ()) -> dict[RunSpec, Any]:
    """Each run's planner config (see :func:`evaluate_planners`), all resolved up front.

    Raises:
        UserError: a missing or bad config file, an unknown key or a wrong value, naming the run.
    """
    from toolkit.planners.run import overrides_for, planner_config

    names = sorted({s.planner for s in specs})
    sections_only = _config_has_sections(config_file, names)
    out = {}
    for spec in specs:
        values = {"source": spec.source} if spec.source else {}
        mine = overrides_for(spec.planner, names, overrides)
        try:
            out[spec] = planner_config(spec.planner, config_file, mine + list(spec.extra), values,
                                       sections_only=sections_only)
        except UserError as exc:
            hint = (" (with several planners, prefix a --set key with the planner's name: "
                    f"--set {spec.planner}.KEY=VALUE)") if len(names) > 1 and mine else ""
            raise UserError(f"{spec.label}: {exc}{hint}") from None
    return out


def _config_has_sections(config_file: str | None, planners: Sequence[str]) -> bool:
    """Whether ``config_file`` holds per-planner sections (``features: {...}``); a flat file is
    only valid with one planner.

    Raises:
        UserError: a flat file given for several planners, or an unreadable file.
    """
    if not config_file:
        return False
    from toolkit.config import load_yaml
    from toolkit.planners import PLANNERS

    data = load_yaml(config_file)
    sections = [k for k in data if k in PLANNERS]
    if sections:
        flat = sorted(k for k in data if k not in PLANNERS)
        if flat:
            raise UserError(f"{config_file}: mixes planner sections ({', '.join(sections)}) with "
                            f"other keys ({', '.join(map(str, flat))})")
        return True
    if len(planners) > 1 and data:
        raise UserError(f"{config_file}: with several planners the config needs one section per "
                        f"planner ({', '.join(f'{p}: {{...}}' for p in planners)})")
    return False


def _metric_config(protocol: str, iou_mode: str, top_k: int, extra: dict) -> MetricConfig:
    return MetricConfig(protocol=protocol, iou_mode=iou_mode, top_k=top_k, **extra)


class SceneTruth:
    """Ground-truth corners and image sizes of a dataset's scenes, each read once.

    A scene whose positive-rectangle file cannot be parsed has no ground truth: the metric
    excludes it (``no_ground_truth``) and :attr:`unreadable` says why, naming the file and line,
    so one bad label file does not stop a whole evaluation.
    """

    def __init__(self, dataset) -> None:
        self.dataset = dataset
        self._corners: dict[str, np.ndarray] = {}
        self._sizes: dict[str, tuple[int, int]] = {}
        #: image id -> the error that made its ground truth unreadable
        self.unreadable: dict[str, str] = {}

    def corners(self, image_id: str) -> np.ndarray:
        """``(N, 4, 2)`` positive corners of one scene (none when its file is unreadable)."""
        if image_id not in self._corners:
            try:
                self._corners[image_id] = self.dataset.scene(image_id).positive_corners()
            except InputFileError as exc:
                self.unreadable[image_id] = str(exc)
                self._corners[image_id] = np.zeros((0, 4, 2))
        return self._corners[image_id]

    def unreadable_of(self, ids: Sequence[str]) -> dict[str, str]:
        """``{id: error}`` of the scenes among ``ids`` whose ground truth could not be read."""
        return {i: self.unreadable[i] for i in ids if i in self.unreadable}

    def sizes(self, ids: Sequence[str]) -> dict[str, tuple[int, int]]:
        """``{id: (width, height)}`` px (the crop protocol clamps its window inside each image)."""
        for i in ids:
            if i not in self._sizes:
                self._sizes[i] = self.dataset.scene(i).image_size_wh
        return {i: self._sizes[i] for i in ids}

    def score(self, predictions, ids: Sequence[str], config: MetricConfig, keep_pairs: bool = False):
        """:func:`toolkit.metrics.evaluate` on ``ids`` with this dataset's truth and image sizes."""
        sizes = self.sizes(ids) if config.protocol == "crop" else None
        return evaluate(predictions, {i: self.corners(i) for i in ids}, config, image_ids=list(ids),
                        image_sizes_wh=sizes, keep_pairs=keep_pairs)


def _report_run(rr: RunResult, combo: tuple[str, str], truth: SceneTruth, top_k: int, metric_extra: dict):
    """A run's folds pooled and scored in the first protocol/IoU mode, for the report (with the
    same metric settings as the figures in metrics.json)."""
    from toolkit.report import ScoredRun

    plans = {i: r for f in rr.folds.values() for i, r in f["plans"].items()}
    preds = predictions_of(plans)
    result = truth.score(preds, list(plans), _metric_config(combo[0], combo[1], top_k, metric_extra),
                         keep_pairs=True)
    return ScoredRun(rr.spec.label, result, preds, {i: r.reason for i, r in plans.items() if r.reason})


def _score_run(rr: RunResult, combos, truth: SceneTruth, objects, top_k: int, metric_extra: dict) -> dict[str, Any]:
    spec = rr.spec
    run: dict[str, Any] = {"run": spec.label, "planner": spec.planner, "source": spec.source, "modes": {}}
    all_plans = {i: r for f in rr.folds.values() for i, r in f["plans"].items()}
    for protocol, iou_mode in combos:
        cfg = _metric_config(protocol, iou_mode, top_k, metric_extra)
        per_fold, pooled_verdicts = {}, {}
        for k, f in rr.folds.items():
            res = truth.score(predictions_of(f["plans"]), f["ids"], cfg)
            per_fold[str(k)] = {"accuracy": res.accuracy, "n_images": res.n_images, "n_success": res.n_success,
                                f"accuracy_top{top_k}": res.accuracy_top_k, "per_image": res.to_json()["per_image"],
                                "missing_predictions": res.missing_predictions,
                                "predictions_file": f["predictions_file"]}
            pooled_verdicts.update(res.verdicts)
        accs = [v["accuracy"] for v in per_fold.values()]
        m, s = mean_std(accs)
        n = sum(v["n_images"] for v in per_fold.values())
        run["modes"][f"{protocol}/{iou_mode}"] = {
            "protocol": protocol, "iou_mode": iou_mode, "iou_threshold": cfg.iou_threshold,
            "angle_threshold_deg": cfg.angle_threshold_deg, "accuracy_mean": m, "accuracy_std": s,
            "n_images": n, "pooled_accuracy": float(np.mean([v.success for v in pooled_verdicts.values()])) if pooled_verdicts else 0.0,
            "folds": per_fold,
            "per_object": object_breakdown(pooled_verdicts, objects),
            "per_branch": branch_rates(all_plans, pooled_verdicts),
        }
    run["latency"] = latency_summary(all_plans)
    reasons: dict[str, int] = {}
    for r in all_plans.values():
        if not r.grasps:
            reasons[r.reason or "no grasp"] = reasons.get(r.reason or "no grasp", 0) + 1
    run["unplanned"] = dict(sorted(reasons.items(), key=lambda kv: -kv[1]))
    return run


def _assemble(runs, skipped, root, split, folds, part, combos, metric: MetricConfig) -> dict[str, Any]:
    head: dict[str, Any] = {"accuracy": 0.0, "n_images": 0, "per_image": {}, "iou_mode": combos[0][1],
                            "protocol": combos[0][0], "iou_threshold": metric.iou_threshold,
                            "angle_threshold_deg": metric.angle_threshold_deg}
    if runs:
        first = runs[0]["modes"][f"{combos[0][0]}/{combos[0][1]}"]
        per_image = {}
        for f in first["folds"].values():
            per_image.update(f["per_image"])
        head.update({"accuracy": first["pooled_accuracy"], "n_images": len(per_image), "per_image": per_image,
                     "run": runs[0]["run"]})
    head.update({
        "cornell": str(Path(root).resolve()), "split_kind": getattr(split, "kind", None), "folds": list(folds),
        "part": part, "runs": runs, "skipped": skipped, "toolkit_version": __version__,
        "summary": summary_rows({"runs": runs}),
    })
    return head


def summary_rows(metrics: dict) -> list[dict[str, Any]]:
    """One row per run x protocol x IoU mode: accuracy mean/std, images, median total latency."""
    rows = []
    for run in metrics["runs"]:
        lat = run.get("latency", {}).get("total", {}).get("median_ms")
        for mode in run["modes"].values():
            rows.append({"planner": run["planner"], "source": run["run"].split("/", 1)[1] if "/" in run["run"] else "default",
                         "protocol": mode["protocol"], "iou": mode["iou_mode"],
                         "accuracy": mode["accuracy_mean"], "std": mode["accuracy_std"],
                         "pooled": mode["pooled_accuracy"],
                         "folds": len(mode["folds"]), "images": mode["n_images"],
                         "median_ms": lat})
    return rows


def summary_markdown(metrics: dict) -> str:
    """The summary table in Markdown (for a paper or a pull request) plus skipped runs."""
    lines = ["| planner | source | protocol | IoU | accuracy (mean ± std over folds) | pooled | folds | images "
             "| median ms/scene |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in metrics["summary"]:
        lat = "-" if r["median_ms"] is None else f"{r['median_ms']:.1f}"
        lines.append(f"| {r['planner']} | {r['source']} | {r['protocol']} | {r['iou']} | "
                     f"{100 * r['accuracy']:.1f} % ± {100 * r['std']:.1f} | {100 * r['pooled']:.1f} % | "
                     f"{r['folds']} | {r['images']} | {lat} |")
    for s in metrics.get("skipped", []):
        lines.append(f"\nSkipped {s['run']}: {s['reason']}")
    for image_id, error in metrics.get("unreadable_ground_truth", {}).items():
        lines.append(f"\nNot scored {image_id} (its ground truth is unreadable): {error}")
    for r in metrics.get("runs", []):
        if r.get("unplanned"):
            why = "; ".join(f"{n} x {reason}" for reason, n in r["unplanned"].items())
            lines.append(f"\n{r['run']}: {sum(r['unplanned'].values())} scene(s) without a grasp (failures, "
                         f"where they have ground truth): {why}")
    iou_t = metrics.get("iou_threshold", MetricConfig.iou_threshold)
    ang_t = metrics.get("angle_threshold_deg", MetricConfig.angle_threshold_deg)
    lines.append(f"\nCornell metric: top-1, IoU > {iou_t:g}, angle <= {ang_t:g} deg; split {metrics.get('split_kind')}, "
                 f"folds {metrics.get('folds')}, part {metrics.get('part')}. Pooled: all the folds' images "
                 f"scored together (differs from the mean over folds when folds differ in size).")
    return "\n".join(lines) + "\n"


def score_predictions_file(predictions_path: str | Path, root: str | Path, out_dir: str | Path, config: MetricConfig,
                           split: str | None = None, fold: int = 0, part: str = "test",
                           options: dict | None = None):
    """``grasptk eval --predictions``: score a predictions file against a dataset (all its scenes,
    or one part of a split fold), write ``metrics.json`` and ``report.html`` into ``out_dir``.

    Returns:
        ``(result, unreadable)``: the :class:`toolkit.metrics.MetricsResult` and ``{image id:
        error}`` of the scenes whose ground truth could not be read (excluded, listed under
        ``no_ground_truth`` and ``unreadable_ground_truth`` in metrics.json).

    Raises:
        UserError: a bad predictions file (naming its line), an empty selection.
    """
    from toolkit.cornell.splits import select_ids
    from toolkit.data import open_dataset
    from toolkit.predictions import read_predictions
    from toolkit.report import ScoredRun, write_scoring_report

    dataset = open_dataset(root)
    predictions = read_predictions(predictions_path, known_ids=dataset.ids)
    ids = select_ids(dataset, split, fold, part)
    if not ids:
        raise UserError(f"{split}: fold {fold} part {part!r} is empty")
    truth = SceneTruth(dataset)
    result = truth.score(predictions, ids, config, keep_pairs=True)
    unreadable = truth.unreadable_of(ids)
    out = Path(out_dir)
    metrics = result.to_json()
    metrics.update({
        "unreadable_ground_truth": unreadable,
        "predictions": str(Path(predictions_path).resolve()), "cornell": str(Path(root).resolve()),
        "layout": dataset.layout, "split": split, "fold": fold if split else None,
        "part": part if split else "all", "ignored_predictions": sorted(set(predictions) - set(ids)),
        "options": options or {}, "toolkit_version": __version__,
    })
    atomic_write_json(out / "metrics.json", metrics)
    where = f"split {split} fold {fold} {part}" if split else "all scenes"
    facts = {"predictions": str(predictions_path), "dataset": f"{root} ({dataset.layout} layout)",
             "images": f"{result.n_images} scored ({where})",
             "metric": f"IoU > {config.iou_threshold} ({config.iou_mode}), angle <= {config.angle_threshold_deg} deg, "
                       f"protocol {config.protocol}"}
    write_scoring_report(out, ScoredRun(Path(predictions_path).stem, result, predictions), truth.corners,
                         lambda i: dataset.scene(i).rgb(), facts, unreadable=unreadable)
    return result, unreadable


def rescore_predictions_file(path: str | Path, root: str | Path, ids: Sequence[str], config: MetricConfig) -> dict[str, bool]:
    """Re-score a saved predictions file (used to check metrics.json against its inputs)."""
    from toolkit.data import open_dataset
    from toolkit.predictions import read_predictions

    ds = open_dataset(root)
    preds = read_predictions(path, known_ids=ds.ids)
    res = SceneTruth(ds).score(preds, ids, config)
    return {k: v.success for k, v in res.verdicts.items()}
