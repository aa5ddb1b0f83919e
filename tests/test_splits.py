"""Splits: disjointness, coverage, determinism, object grouping, legacy rule, JSON, CLI."""

from __future__ import annotations

import json
import math

import pytest

from toolkit.cli import main
from toolkit.cornell import CornellDataset, ObjectInfo
from toolkit.cornell.splits import (
    consecutive_groups,
    load_split,
    make_image_split,
    make_legacy_split,
    make_object_split,
    make_split,
    save_split,
    split_from_dict,
)
from toolkit.errors import UserError

IDS = [f"pcd{n:04d}" for n in range(100, 150)]  # 50 ids


def check_partition(split, ids):
    """Every fold partitions ``ids``; every id is in exactly one test part."""
    ids = set(ids)
    tests = []
    for k, f in enumerate(split.folds):
        train, val, test = set(f.train), set(f.val), set(f.test)
        assert not train & val and not train & test and not val & test, k
        assert train | val | test == ids, k
        assert len(f.train) == len(train) and list(f.train) == split.part(k, "train")
        assert train and test
        tests += f.test
    assert sorted(tests) == sorted(ids) and len(tests) == len(ids)


def test_image_split_partition_sizes_and_val():
    s = make_image_split(IDS, folds=5, seed=0, val_fraction=0.1)
    check_partition(s, IDS)
    assert [len(f.test) for f in s.folds] == [10] * 5
    assert [len(f.val) for f in s.folds] == [4] * 5  # round(0.1 * 40)
    assert s.kind == "image" and s.seed == 0 and s.n_images == 50
    s7 = make_image_split(IDS[:23], folds=5, seed=1)
    assert sorted(len(f.test) for f in s7.folds) == [4, 4, 5, 5, 5]


@pytest.mark.parametrize("n,folds,seed", [(7, 2, 0), (13, 3, 5), (31, 5, 11), (64, 10, 2)])
def test_splits_partition_for_many_sizes(n, folds, seed):
    ids = [f"pcd{k:04d}" for k in range(100, 100 + n)]
    check_partition(make_image_split(ids, folds=folds, seed=seed), ids)
    sizes = [len(f.test) for f in make_image_split(ids, folds=folds, seed=seed).folds]
    assert max(sizes) - min(sizes) <= 1
    check_partition(make_object_split(ids, folds=folds, seed=seed, group_size=2), ids)


def test_image_split_determinism_and_seed():
    a = make_image_split(IDS, seed=3)
    assert a == make_image_split(list(reversed(IDS)), seed=3)  # input order does not matter
    b = make_image_split(IDS, seed=4)
    assert [f.test for f in a.folds] != [f.test for f in b.folds]


def test_val_fraction_zero_and_small():
    s = make_image_split(IDS, val_fraction=0.0)
    assert all(len(f.val) == 0 for f in s.folds)
    s = make_image_split(IDS[:10], folds=2, val_fraction=0.01)
    assert all(len(f.val) == 1 for f in s.folds)  # rounds to 0, at least one


def objects_of(ids, sizes):
    """Object ids for consecutive runs of the given sizes."""
    out, k = {}, 0
    for obj, size in enumerate(sizes):
        for i in ids[k:k + size]:
            out[i] = ObjectInfo(obj, f"cat{obj % 3}")
        k += size
    return out


def test_object_split_keeps_objects_whole():
    sizes = [3, 7, 2, 5, 5, 4, 6, 1, 8, 9]  # 50 images, 10 objects
    objects = objects_of(IDS, sizes)
    s = make_object_split(IDS, folds=5, seed=0, objects=objects)
    check_partition(s, IDS)
    assert s.group_rule == "z.txt" and s.warnings == ()
    for f in s.folds:
        for part in (f.train, f.val, f.test):
            objs_here = {objects[i].object_id for i in part}
            others = set(f.train + f.val + f.test) - set(part)
            assert not objs_here & {objects[i].object_id for i in others}
    sizes_test = sorted(len(f.test) for f in s.folds)
    assert sum(sizes_test) == 50 and sizes_test[-1] - sizes_test[0] <= 9
    assert s != make_object_split(IDS, folds=5, seed=1, objects=objects)
    assert s == make_object_split(IDS, folds=5, seed=0, objects=objects)


def test_object_split_unlisted_images_are_own_objects():
    objects = objects_of(IDS[:40], [10, 10, 10, 10])
    s = make_object_split(IDS, folds=5, objects=objects)
    check_partition(s, IDS)
    assert "10 images have no z.txt object id" in s.warnings[0]


def test_consecutive_groups_rule():
    ids = [f"pcd{n:04d}" for n in [*range(100, 108), 110, 111, 200]]
    assert consecutive_groups(ids, 5) == [
        [f"pcd{n:04d}" for n in range(100, 105)], ["pcd0105", "pcd0106", "pcd0107"],
        ["pcd0110", "pcd0111"], ["pcd0200"]]
    with pytest.raises(UserError):
        consecutive_groups(ids, 0)


def test_object_split_fallback_without_objects():
    s = make_object_split(IDS, folds=5, seed=2, group_size=5)
    check_partition(s, IDS)
    assert s.group_rule == "consecutive-runs:group_size=5"
    assert "fell back" in s.warnings[0]
    groups = consecutive_groups(IDS, 5)
    for f in s.folds:
        for g in groups:
            assert set(g) <= set(f.test) or not set(g) & set(f.test)
            assert set(g) <= set(f.val) or not set(g) & set(f.val)


def test_legacy_split_885():
    ids = [f"pcd{n:04d}" for n in [*range(100, 950), *range(1000, 1035)]]
    assert len(ids) == 885
    s = make_legacy_split(ids)
    (f,) = s.folds
    # the last 89 = 54 of 0100-0949 (0896..0949) + all 35 of 1000-1034
    assert len(f.test) == 89 and f.test[0] == "pcd0896" and f.test[-1] == "pcd1034"
    assert len(f.val) == math.ceil(0.1 * 796) == 80
    assert list(f.train + f.val + f.test) == ids  # sorted, contiguous
    assert s.seed is None and s.group_rule == "sorted-last-10%"


def test_legacy_split_without_a_test_part_trains_on_the_whole_root():
    s = make_legacy_split(IDS[:30], test_fraction=0.0, val_fraction=0.2)
    (f,) = s.folds
    assert f.test == () and len(f.val) == 6 and list(f.train + f.val) == sorted(IDS[:30])
    assert s.group_rule == "sorted, no test part"
    with pytest.raises(UserError, match="use 0 for no test part"):
        make_legacy_split(IDS, test_fraction=1e-12)
    with pytest.raises(UserError, match="too few"):
        make_legacy_split(IDS[:1], test_fraction=0.0)
    with pytest.raises(UserError, match="test_fraction"):
        make_legacy_split(IDS, test_fraction=-0.1)


def test_split_errors():
    with pytest.raises(UserError, match="at least 2"):
        make_image_split(IDS, folds=1)
    with pytest.raises(UserError, match="need at least 60"):
        make_image_split(IDS, folds=60)
    with pytest.raises(UserError, match="objects"):
        make_object_split(IDS[:10], folds=5, group_size=5)  # only 2 pseudo-objects
    with pytest.raises(UserError, match="seed"):
        make_image_split(IDS, seed=-1)
    with pytest.raises(UserError, match="kind"):
        make_split(IDS, "random")
    s = make_image_split(IDS)
    with pytest.raises(UserError, match="out of range"):
        s.part(5, "test")
    with pytest.raises(UserError, match="part"):
        s.part(0, "holdout")
    assert s.part(0, "all") == IDS


def test_json_round_trip(tmp_path):
    s = make_object_split(IDS, folds=4, seed=9)
    p = tmp_path / "sub" / "split.json"
    save_split(s, p)
    data = json.loads(p.read_text())
    assert set(data) >= {"kind", "seed", "folds", "root", "n_images", "group_rule", "warnings"}
    assert set(data["folds"][0]) == {"train", "val", "test"}
    back = load_split(p)
    assert back == s and back.part(2, "val") == s.part(2, "val") and back.warnings == s.warnings


def test_load_split_rejects_malformed(tmp_path):
    good = make_image_split(IDS, folds=2).to_dict()
    cases = {
        "overlap": {**good, "folds": [{**good["folds"][0], "val": good["folds"][0]["test"][:1]}, good["folds"][1]]},
        "two tests": {**good, "folds": [good["folds"][0], good["folds"][0]]},
        "kind": {**good, "kind": "weird"},
        "folds": {**good, "folds": []},
        "types": {**good, "folds": [{"train": [1], "val": [], "test": []}]},
        "count": {**good, "n_images": 3},
    }
    for name, data in cases.items():
        with pytest.raises(UserError, match="malformed split"):
            split_from_dict(data, name)
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(UserError, match="bad.json:1: not valid JSON"):
        load_split(p)
    with pytest.raises(UserError, match="cannot read"):
        load_split(tmp_path / "missing.json")


def test_dataset_object_split_uses_z_txt(tmp_path):
    folder = tmp_path / "01"
    folder.mkdir()
    for n in range(100, 112):
        (folder / f"pcd{n:04d}cpos.txt").write_text("")
    (tmp_path / "z.txt").write_text("".join(f"{n} {(n - 100) // 3} thing p\n" for n in range(100, 112)))
    ds = CornellDataset(tmp_path)
    s = make_object_split(ds, folds=4, seed=0)
    assert s.group_rule == "z.txt" and s.root == str(tmp_path)
    assert sorted(tuple(f.test) for f in s.folds) == [
        tuple(f"pcd{n:04d}" for n in range(k, k + 3)) for k in (100, 103, 106, 109)]


def test_cli_writes_split(cornell_sample, tmp_path, capsys):
    out = tmp_path / "splits.json"
    rc = main(["split", str(cornell_sample), "--kind", "object", "--folds", "3", "--seed", "1",
               "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert text.count("fold ") == 3 and "consecutive-runs" in text and "warning:" in text
    s = load_split(out)
    assert s.kind == "object" and s.seed == 1 and len(s.folds) == 3 and s.n_images == 30
    check_partition(s, CornellDataset(cornell_sample).ids)


def test_cli_config_and_set(cornell_sample, tmp_path):
    cfg = tmp_path / "split.yaml"
    out = tmp_path / "s.json"
    cfg.write_text(f"root: {cornell_sample}\nkind: image\nfolds: 3\nout: {out}\n")
    assert main(["split", "--config", str(cfg), "--set", "seed=5", "--folds", "4"]) == 0
    s = load_split(out)
    assert (s.kind, s.seed, len(s.folds)) == ("image", 5, 4)
    assert main(["split", str(tmp_path / "nowhere"), "--out", str(out)]) == 2
    assert main(["split", "--config", str(cfg), "--set", "bogus=1"]) == 2
