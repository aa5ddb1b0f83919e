"""The demo's training routes on a given root (toolkit.demo_routes, `grasptk demo --data ROOT`)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from toolkit.demo_routes import (
    RECIPE,
    ROUTES,
    Trained,
    fold_dataset,
    parse_models,
    parse_routes,
    route_markdown,
    route_specs,
    route_table,
    training_note,
)
from toolkit.errors import UserError


def test_parse_routes_and_models():
    assert parse_routes("all") == ROUTES
    assert parse_routes("synth-real, real") == ("real", "synth-real")  # canonical order
    assert parse_models("all") == tuple(RECIPE)
    assert parse_models("objects,edges") == ("edges", "objects")
    with pytest.raises(UserError, match="synthetic"):
        parse_routes("synthetic")
    with pytest.raises(UserError, match="valid: all or a list of edges"):
        parse_models("edge")


def _converted(root: Path, ids: list[str], missing: str) -> Path:
    """A ``--part all`` conversion: every image in images/train (but ``missing``), one OBB line each."""
    import cv2

    for i in ids:
        if i == missing:
            continue
        (root / "images" / "train").mkdir(parents=True, exist_ok=True)
        (root / "labels" / "train").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / "images" / "train" / f"{i}.png"), np.full((32, 40, 3), 120, np.uint8))
        (root / "labels" / "train" / f"{i}.txt").write_text("0 0.2 0.2 0.6 0.2 0.6 0.5 0.2 0.5\n")
    (root / "data.yaml").write_text(yaml.safe_dump({"path": str(root), "train": "images/train",
                                                    "val": "images/train", "names": {0: "edge", 1: "corner"}}))
    return root


def test_fold_dataset_lists_exactly_the_fold_parts(tmp_path):
    from toolkit.cornell.splits import make_image_split
    from toolkit.train import validate_dataset

    ids = [f"pcd{100 + i:04d}" for i in range(12)]
    split = make_image_split(ids, folds=3, seed=1, val_fraction=0.25)
    missing = split.part(1, "train")[0]  # a scene the conversion skipped
    conv = _converted(tmp_path / "conv", ids, missing)
    for k in range(3):
        data_yaml = fold_dataset(conv, split, k, tmp_path / f"fold{k}")
        info = validate_dataset(data_yaml, "obb")
        got = {p: sorted(q.stem for q in info.images[p]) for p in ("train", "val", "test")}
        want = {p: sorted(i for i in split.part(k, p) if i != missing) for p in ("train", "val", "test")}
        assert got == want
        assert not set(got["train"]) & set(got["test"]) and not set(got["val"]) & set(got["test"])
        assert info.names == ["edge", "corner"]


def _run(label: str, accs: dict[int, float], n: int = 6, branches: dict | None = None) -> dict:
    folds = {str(k): {"accuracy": a, "n_images": n} for k, a in accs.items()}
    planner, source = label.split("/", 1)
    per_branch = {b: {"images": c, "accuracy": 0.5} for b, c in (branches or {}).items()}
    return {"run": label, "planner": planner, "source": source,
            "modes": {"full/exact": {"folds": folds, "per_branch": per_branch}}}


def _trained(kind, route, fold, seconds, tmp_path) -> Trained:
    name = {"edges": "edges-obb", "grasps": "grasps-obb", "objects": "household-detect"}[kind]
    run = tmp_path / f"{name}-{route}" if fold is None else tmp_path / f"{name}-{route}-f{fold}"
    return Trained(kind, route, fold, run, run / "export", seconds)


def test_route_specs_and_table_know_the_answer(tmp_path):
    trained = [_trained("edges", "synth", None, 100.0, tmp_path), _trained("grasps", "synth", None, 50.0, tmp_path),
               _trained("objects", "synth", None, 30.0, tmp_path)]
    for k in (0, 1):
        for kind, s in (("edges", 10.0), ("grasps", 20.0), ("objects", 5.0)):
            trained += [_trained(kind, "real", k, s, tmp_path), _trained(kind, "synth-real", k, s + 1, tmp_path)]
    specs, index = route_specs(trained)
    labels = {s.label: s for s in specs}
    assert labels["features/model:edges-obb-real-f1"].folds == (1,)
    assert labels["features/model:edges-obb-synth"].folds is None  # the shared model: every fold
    det = labels["sbconvnet/model:grasps-obb-synth-real-f0"].extra
    assert det == (f"detector={tmp_path / 'household-detect-synth-real-f0' / 'export' / 'model.onnx'}",)
    assert index["sbconvnet/model:grasps-obb-real-f0"] == ("sbconvnet + grasp OBBs + detector", "real", (0,))
    assert len(specs) == 2 + 2 * 2 * 2  # synth: 2 roles; real and synth-real: 2 roles x 2 folds
    only_real, _ = route_specs(trained, ("real",))
    assert {s.label.rsplit("-", 1)[-1] for s in only_real} == {"f0", "f1"}

    runs = [_run("features/labeller", {0: 0.5, 1: 1.0, 2: 0.0}, branches={"parallel_edges": 7, "rotational_search": 2}),
            _run("features/model:edges-obb-real-f0", {0: 0.25}, branches={"rotational_search": 6}),
            _run("features/model:edges-obb-real-f1", {1: 0.75}, branches={"single_edge": 2, "rotational_search": 4,
                                                                          "parallel_edges (fallback: labeller)": 3}),
            _run("features/model:edges-obb-synth", {0: 1.0, 1: 1.0}),
            _run("features/model:edges-obb-synth-real-f0", {0: 0.5}),
            _run("features/model:edges-obb-synth-real-f1", {1: 0.5})]
    rows = {(r["role"], r["route"]): r for r in route_table({"runs": runs}, index, trained, [0, 1])}
    free = rows[("features (training-free)", "none")]
    assert free["per_fold"] == {"0": 0.5, "1": 1.0} and free["accuracy_mean"] == 0.75  # fold 2 not compared
    real = rows[("features + edge/corner model", "real")]
    assert real["accuracy_mean"] == 0.5 and real["accuracy_std"] == pytest.approx(np.std([0.25, 0.75], ddof=1))
    assert real["train_s"] == 20.0 and real["images"] == 12
    # neither the rotational search nor the labeller standing in for the model owes anything to it
    assert real["source_scenes"] == 2 and free["source_scenes"] == 7
    assert rows[("features + edge/corner model", "synth")]["train_s"] == 100.0
    assert rows[("features + edge/corner model", "synth-real")]["train_s"] == 100.0 + 2 * 11.0  # pre-training once
    assert ("sbconvnet + grasp OBBs + detector", "real") not in rows  # no run scored
    note = training_note([Trained("edges", "synth", None, tmp_path, tmp_path, 1.0, 4, 256),
                          Trained("edges", "real", 0, tmp_path, tmp_path, 1.0, 5, 256),
                          Trained("edges", "synth-real", 0, tmp_path, tmp_path, 1.0, 5, 256)])
    assert note == "synthetic pre-training: edges 4 epochs at 256 px; real: edges 5 epochs at 256 px"
    md = route_markdown(list(rows.values()), "Epochs: test.")
    assert "| features + edge/corner model | synthetic then real | 50.0 % ± 0.0 | 2 | 12 | 0 | 2.0 |" in md


def _opts(**kw):
    base = {"seed": 0, "workers": 1, "models": "grasp-network", "synth_scenes": 10, "synth_data": "", "epochs": 1,
            "pretrain_epochs": 1, "imgsz": 32}
    return SimpleNamespace(**{**base, **kw})


class _Steps:
    def __init__(self):
        self.skipped = []

    def start(self, what):
        import time

        return time.perf_counter()

    def done(self, t0, note=""):
        pass

    def skip(self, what, why):
        self.skipped.append((what, why))


def test_grasp_network_routes_pretrain_once_and_fine_tune_from_it(synth_root, tmp_path):
    """The grasp network through the routes: one pre-training, per fold from scratch and from it."""
    pytest.importorskip("torch")
    pytest.importorskip("onnxruntime")
    from toolkit.cornell.splits import make_object_split, save_split
    from toolkit.data import open_dataset
    from toolkit.demo_routes import train_routes

    split = make_object_split(open_dataset(synth_root), folds=3, seed=0)
    save_split(split, tmp_path / "split.json")
    steps = _Steps()
    trained, failed = train_routes(synth_root, tmp_path, split, tmp_path / "split.json", [0, 2], ROUTES,
                                   _opts(synth_scenes=6), steps)
    assert failed == [] and steps.skipped == []
    got = sorted((t.route, t.fold) for t in trained)
    assert got == [("real", 0), ("real", 2), ("synth", None), ("synth-real", 0), ("synth-real", 2)]
    by = {(t.route, t.fold): t for t in trained}
    pre = by[("synth", None)].run_dir
    assert pre == tmp_path / "synth" / "training" / "grasp-network-synth"
    ft = yaml.safe_load((by[("synth-real", 2)].run_dir / "config.yaml").read_text())
    assert ft["init"] == str((pre / "weights" / "best.pt").resolve()) and len(ft["init_sha256"]) == 64
    assert ft["fold"] == 2 and ft["split"] == str(tmp_path / "split.json") and ft["epochs"] == 1
    scratch = yaml.safe_load((by[("real", 0)].run_dir / "config.yaml").read_text())
    assert scratch["init"] is None and "init_sha256" not in scratch
    meta = json.loads((by[("synth-real", 0)].bundle / "model.json").read_text())
    assert meta["init"]["sha256"] == yaml.safe_load((by[("synth-real", 0)].run_dir / "config.yaml").read_text())[
        "init_sha256"]
    assert all(t.train_s > 0 for t in trained)


@pytest.mark.slow
def test_demo_route_comparison_end_to_end(synth_root, tmp_path, capsys):
    """`grasptk demo --data ROOT --fold all`: a few synthetic scenes stand in for the real root."""
    from toolkit.cli import main

    out = tmp_path / "demo"
    assert main(["demo", "--data", str(synth_root), "--out", str(out), "--fold", "all", "--set", "folds=2",
                 "--synth-scenes", "6", "--epochs", "1", "--pretrain-epochs", "1", "--imgsz", "64",
                 "--models", "edges,grasps,objects", "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    m = json.loads((out / "report" / "metrics.json").read_text())
    r = m["routes"]
    assert r["folds"] == [0, 1] and r["routes"] == list(ROUTES)
    assert {(t["route"], t["epochs"], t["imgsz"]) for t in r["trained"]} == {(x, 1, 64) for x in ROUTES}
    rows = {(x["role"], x["route"]): x for x in r["rows"]}
    for role in ("features + edge/corner model", "sbconvnet + grasp OBBs + detector"):
        for route in ROUTES:
            assert set(rows[(role, route)]["per_fold"]) == {"0", "1"}, (role, route)
            assert rows[(role, route)]["train_s"] > 0
            assert 0.0 <= rows[(role, route)]["accuracy_mean"] <= 1.0
    assert set(rows[("features (training-free)", "none")]["per_fold"]) == {"0", "1"}
    summary = (out / "report" / "summary.md").read_text()
    assert "## Training routes" in summary and "synthetic then real" in summary and "Training routes" in printed
    page = (out / "report" / "report.html").read_text()
    assert page.index("<h2>Training routes") > page.index("<h2>Summary") and "synthetic then real" in page
    # each fold's models never saw its test scenes; the fine-tuning started from the shared pre-training
    split = json.loads((out / "split.json").read_text())
    for k in (0, 1):
        lists = {p: {Path(line).stem for line in (out / "datasets" / f"fold{k}" / "edges" / f"{p}.txt").read_text().split()}
                 for p in ("train", "val", "test")}
        assert lists["test"] and not lists["test"] & (lists["train"] | lists["val"])
        assert lists["test"] == set(split["folds"][k]["test"])
        cfg = yaml.safe_load((out / "training" / f"edges-obb-synth-real-f{k}" / "config.yaml").read_text())
        assert cfg["init"] == str((out / "synth" / "training" / "edges-obb-synth" / "weights" / "best.pt").resolve())
        # fine-tuning keeps the pre-trained backbone; from scratch every layer learns with
        # Ultralytics' own optimiser settings
        assert (cfg["freeze"], cfg["optimizer"], cfg["lr0"], cfg["warmup_epochs"]) == (10, "AdamW", 0.0001, 0.0)
        scratch = yaml.safe_load((out / "training" / f"edges-obb-real-f{k}" / "config.yaml").read_text())
        assert scratch["init"] is None and scratch["freeze"] is None and scratch["optimizer"] == "auto"


def test_pretraining_scenes_mix_every_default_and_hard_class(monkeypatch, tmp_path):
    """configs/synth-pretrain.yaml: the models see the classes the sample lacks, all alike."""
    import toolkit.synth as synth
    from toolkit.demo_routes import synthetic_root
    from toolkit.synth.config import DEFAULT_CATEGORIES, HARD_CATEGORIES

    seen = {}
    monkeypatch.setattr(synth, "generate_dataset", lambda root, **kw: seen.update(kw, root=root))
    root = synthetic_root(tmp_path, 12, 1000, 1, _Steps())
    weights = seen["config"].objects.category_weights
    assert root == tmp_path / "synth" / "scenes" and seen["n_scenes"] == 12 and seen["seed"] == 1000
    assert set(weights) == set(DEFAULT_CATEGORIES) | set(HARD_CATEGORIES)
    assert set(weights.values()) == {1.0}
