"""Cornell train/val/test splits: image-wise and object-wise k-fold, and the legacy 90/10 split.

Kinds:

* ``image``: ids shuffled with ``numpy.random.default_rng(seed)`` and cut into ``folds`` test
  parts of near-equal size (sizes differ by at most one).
* ``object``: whole objects go to one test fold. Objects come from ``z.txt``; an image that
  ``z.txt`` does not list becomes an object of its own (with a warning). Without ``z.txt``
  the **fallback rule** applies: Cornell photographs each object in several consecutive images,
  so the sorted image numbers are cut into runs of consecutive numbers (a gap starts a new run)
  and each run into pseudo-objects of ``group_size`` images (the last of a run may be smaller).
  The rule and a warning are recorded in the split (``group_rule``, ``warnings``). Objects are
  shuffled with the seed and each is given to the fold with the fewest images so far.
* ``legacy``: the sorted split used by the reference repositories (there called object-wise):
  ids sorted by number, the last ``ceil(test_fraction * n)`` are the test part, the rest train.
  One fold. ``test_fraction`` 0 leaves the test part empty: a whole root trains and validates
  (models meant for other scenes).

Validation: for each fold, ``val`` is drawn from the non-test ids (for ``object``: whole
objects) with ``default_rng([seed, fold])``; its size is ``round(val_fraction * n_non_test)``
images (at least one when ``val_fraction > 0`` and at least two non-test ids or objects
remain). For ``legacy`` it is the last ``ceil(val_fraction * n_train)`` ids of the sorted train
part (deterministic). ``train`` is the rest. ``val`` never overlaps ``test``.

JSON form (``save_split``/``load_split``)::

    {"kind": "image", "seed": 0, "folds": [{"train": [...], "val": [...], "test": [...]}, ...],
     "root": "/data/cornell", "n_images": 885, "group_rule": "...", "warnings": [...],
     "params": {"folds": 5, "val_fraction": 0.1}}
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolkit.cornell.reader import normalise_image_id
from toolkit.data import id_sort_key
from toolkit.errors import UserError
from toolkit.io import atomic_write_json

_TRAILING_NUM = re.compile(r"(\d+)$")

KINDS = ("image", "object", "legacy")
PARTS = ("train", "val", "test", "all")

__all__ = [
    "KINDS",
    "PARTS",
    "Fold",
    "Split",
    "make_image_split",
    "make_object_split",
    "make_legacy_split",
    "make_split",
    "consecutive_groups",
    "save_split",
    "load_split",
    "split_from_dict",
    "select_ids",
    "check_split_ids",
]


@dataclass(frozen=True)
class Fold:
    """One fold: disjoint sorted id tuples ``train``, ``val``, ``test``."""

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]

    def to_dict(self) -> dict[str, list[str]]:
        return {"train": list(self.train), "val": list(self.val), "test": list(self.test)}


@dataclass(frozen=True)
class Split:
    """A saved split: ``folds`` plus how it was made.

    Attributes:
        kind: ``image``, ``object`` or ``legacy``.
        seed: the seed used (None for ``legacy``).
        folds: the folds.
        root: the dataset root it was made from (informational), or None.
        n_images: number of distinct ids over all parts.
        group_rule: how images were grouped (``image``, ``z.txt``, ``consecutive-runs:group_size=5``,
            ``sorted-last-10%``).
        warnings: messages recorded while making it (fallbacks, unlisted images).
        params: the remaining options it was made with (``val_fraction``, ``group_size``, ...).
    """

    kind: str
    seed: int | None
    folds: tuple[Fold, ...]
    root: str | None = None
    n_images: int = 0
    group_rule: str = ""
    warnings: tuple[str, ...] = field(default=())
    params: dict = field(default_factory=dict, compare=False)

    def part(self, fold: int, part: str) -> list[str]:
        """Ids of ``part`` (``train``, ``val``, ``test`` or ``all``) of fold ``fold``, sorted.

        Raises:
            UserError: fold out of range or unknown part.
        """
        if not isinstance(fold, (int, np.integer)) or not 0 <= fold < len(self.folds):
            raise UserError(f"fold {fold!r} out of range: this split has folds 0..{len(self.folds) - 1}")
        if part not in PARTS:
            raise UserError(f"unknown split part {part!r}; valid: {', '.join(PARTS)}")
        f = self.folds[fold]
        if part == "all":
            return _sorted_ids([*f.train, *f.val, *f.test])
        return list(getattr(f, part))

    def all_ids(self) -> list[str]:
        """Every id in the split, sorted by image number."""
        return _sorted_ids({i for f in self.folds for i in (*f.train, *f.val, *f.test)})

    def to_dict(self) -> dict:
        return {"kind": self.kind, "seed": self.seed, "folds": [f.to_dict() for f in self.folds],
                "root": self.root, "n_images": self.n_images, "group_rule": self.group_rule,
                "warnings": list(self.warnings), "params": dict(self.params)}

    def summary_lines(self) -> list[str]:
        """One line per fold: part sizes."""
        return [f"fold {k}: train {len(f.train)}  val {len(f.val)}  test {len(f.test)}"
                for k, f in enumerate(self.folds)]


# --------------------------------------------------------------------------------------------
# helpers


def _sorted_ids(ids: Iterable[str]) -> list[str]:
    return sorted(ids, key=id_sort_key)


def _normalised(image_id) -> str:
    """Cornell ids (``100``, ``pcd0100``) in their ``pcdNNNN`` form; other ids (own-data
    layouts) as they are."""
    try:
        return normalise_image_id(image_id) if isinstance(image_id, int) or str(image_id)[:1].isdigit() \
            or str(image_id).lower().startswith("pcd") else str(image_id)
    except ValueError:
        return str(image_id)


def _trailing_number(image_id: str) -> int | None:
    m = _TRAILING_NUM.search(image_id)
    return int(m.group(1)) if m else None


def _ids_and_root(source) -> tuple[list[str], str | None]:
    """Accept a CornellDataset (anything with ``.ids`` and ``.root``) or a sequence of ids."""
    if hasattr(source, "ids"):
        ids, root = list(source.ids), str(source.root)
    else:
        ids, root = [_normalised(i) for i in source], None
    if len(set(ids)) != len(ids):
        raise UserError("split: duplicate image ids in the input")
    if not ids:
        raise UserError("split: no image ids")
    return _sorted_ids(ids), root


def _check_args(n_groups: int, folds: int, val_fraction: float, seed: int, what: str) -> None:
    if folds < 2:
        raise UserError(f"split: --folds must be at least 2, got {folds}")
    if folds > n_groups:
        raise UserError(f"split: {folds} folds need at least {folds} {what}, the dataset has {n_groups}")
    if not 0.0 <= val_fraction < 1.0:
        raise UserError(f"split: val_fraction must be in [0, 1), got {val_fraction}")
    if seed < 0:
        raise UserError(f"split: seed must be >= 0, got {seed}")


def _n_val(val_fraction: float, n_rest: int, n_units: int) -> int:
    """Validation size in images: ``round(val_fraction * n_rest)``, at least 1 when possible."""
    n = int(math.floor(val_fraction * n_rest + 0.5))
    if val_fraction > 0 and n == 0 and n_units >= 2:
        n = 1
    return n


def _grouped_folds(groups: Sequence[Sequence[str]], folds: int, seed: int,
                   val_fraction: float) -> tuple[Fold, ...]:
    """k-fold over groups (each group stays in one part): test by greedy balance, then val.

    Args:
        groups: lists of ids, in a deterministic (sorted) order.
    """
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(groups))
    fold_groups: list[list[int]] = [[] for _ in range(folds)]
    sizes = np.zeros(folds, dtype=np.int64)
    for g in order:
        k = int(np.argmin(sizes))  # first fold with the fewest images
        fold_groups[k].append(int(g))
        sizes[k] += len(groups[g])

    def pick(gs: Iterable[int]) -> list[str]:
        return _sorted_ids(i for g in gs for i in groups[g])

    out = []
    for k in range(folds):  # every fold holds >= 1 group, so >= 1 group remains outside it
        test_g = set(fold_groups[k])
        rest_g = [g for g in range(len(groups)) if g not in test_g]
        n_rest = sum(len(groups[g]) for g in rest_g)
        target = _n_val(val_fraction, n_rest, len(rest_g))
        fold_rng = np.random.default_rng([seed, k])
        val_g: set[int] = set()
        n_val = 0
        for g in fold_rng.permutation(rest_g):
            if n_val >= target or len(val_g) >= len(rest_g) - 1:  # keep >= 1 group for train
                break
            val_g.add(int(g))
            n_val += len(groups[g])
        out.append(Fold(train=tuple(pick(g for g in rest_g if g not in val_g)),
                        val=tuple(pick(sorted(val_g))), test=tuple(pick(sorted(test_g)))))
    return tuple(out)


def consecutive_groups(ids: Sequence[str], group_size: int = 5) -> list[list[str]]:
    """The fallback object rule: runs of consecutive image numbers cut into ``group_size`` chunks.

    Example: numbers 100..107, 110, 111 with ``group_size=5`` ->
    ``[100..104], [105..107], [110, 111]``.

    Args:
        ids: image ids (any order).
        group_size: images per pseudo-object (>= 1).

    Returns:
        Groups of ids, sorted by number.
    """
    if group_size < 1:
        raise UserError(f"split: group_size must be >= 1, got {group_size}")
    groups: list[list[str]] = []
    run: list[str] = []
    prev = None
    for i in _sorted_ids(ids):
        n = _trailing_number(i)
        if run and (n is None or prev is None or n != prev + 1 or len(run) == group_size):
            groups.append(run)
            run = []
        run.append(i)
        prev = n
    if run:
        groups.append(run)
    return groups


# --------------------------------------------------------------------------------------------
# the three kinds


def make_image_split(source, folds: int = 5, seed: int = 0, val_fraction: float = 0.1) -> Split:
    """Image-wise k-fold (see module docstring).

    Args:
        source: a CornellDataset or a sequence of image ids.
        folds: number of folds (>= 2, <= number of images).
        seed: seed for ``numpy.random.default_rng``.
        val_fraction: share of each fold's non-test images used for validation.
    """
    ids, root = _ids_and_root(source)
    _check_args(len(ids), folds, val_fraction, seed, "images")
    f = _grouped_folds([[i] for i in ids], folds, seed, val_fraction)
    return Split("image", int(seed), f, root, len(ids), "image",
                 params={"folds": folds, "val_fraction": val_fraction})


def make_object_split(source, folds: int = 5, seed: int = 0, val_fraction: float = 0.1,
                      objects: Mapping[str, object] | None = None, group_size: int = 5) -> Split:
    """Object-wise k-fold: every object's images lie in one test fold (see module docstring).

    Args:
        source: a CornellDataset (its ``objects`` are used) or a sequence of image ids.
        folds, seed, val_fraction: as :func:`make_image_split`.
        objects: ``{image_id: ObjectInfo or object id}``; overrides ``source.objects``.
        group_size: pseudo-object size for the fallback rule when there are no objects.
    """
    ids, root = _ids_and_root(source)
    if objects is None:
        objects = getattr(source, "objects", None)
    warnings: list[str] = []
    if objects is None:
        groups = consecutive_groups(ids, group_size)
        rule = f"consecutive-runs:group_size={group_size}"
        warnings.append(f"no z.txt object ids: fell back to pseudo-objects of {group_size} "
                        f"consecutive image numbers ({len(groups)} groups)")
    else:
        by_object: dict[object, list[str]] = {}
        unlisted = []
        for i in ids:
            info = objects.get(i)
            if info is None:
                unlisted.append(i)
                continue
            key = getattr(info, "object_id", info)
            by_object.setdefault(key, []).append(i)
        groups = [by_object[k] for k in sorted(by_object, key=lambda k: (str(type(k)), k))]
        groups += [[i] for i in unlisted]
        rule = "z.txt"
        if unlisted:
            warnings.append(f"{len(unlisted)} images have no z.txt object id; each is its own "
                            f"object (first: {unlisted[0]})")
    _check_args(len(groups), folds, val_fraction, seed, "objects")
    f = _grouped_folds(groups, folds, seed, val_fraction)
    return Split("object", int(seed), f, root, len(ids), rule, tuple(warnings),
                 params={"folds": folds, "val_fraction": val_fraction, "group_size": group_size})


def make_legacy_split(source, test_fraction: float = 0.1, val_fraction: float = 0.1) -> Split:
    """The sorted split: last ``ceil(test_fraction * n)`` ids test, val = last of the train part.

    Args:
        source: a CornellDataset or a sequence of image ids.
        test_fraction: share of images in the test part (0.1 gives the last 89 of 885); 0: no
            test part, every id trains or validates (models for use on other scenes).
        val_fraction: share of the train part, taken from its end, used for validation.
    """
    ids, root = _ids_and_root(source)
    if not 0.0 <= test_fraction < 1.0 or not 0.0 <= val_fraction < 1.0:
        raise UserError(f"split: need 0 <= test_fraction < 1 and 0 <= val_fraction < 1, "
                        f"got {test_fraction}, {val_fraction}")
    n_test = min(len(ids) - 1, math.ceil(test_fraction * len(ids) - 1e-9))
    if len(ids) < 2:
        raise UserError(f"split: {len(ids)} images are too few for a legacy split")
    if n_test < 1 and test_fraction > 0:
        raise UserError(f"split: test_fraction {test_fraction} gives no test image of {len(ids)}; "
                        f"use 0 for no test part")
    rest, test = ids[: len(ids) - n_test], ids[len(ids) - n_test:]
    n_val = min(len(rest) - 1, math.ceil(val_fraction * len(rest) - 1e-9))
    train, val = rest[: len(rest) - n_val], rest[len(rest) - n_val:]
    rule = f"sorted-last-{test_fraction * 100:g}%" if n_test else "sorted, no test part"
    fold = Fold(tuple(train), tuple(val), tuple(test))
    return Split("legacy", None, (fold,), root, len(ids), rule,
                 params={"test_fraction": test_fraction, "val_fraction": val_fraction})


def make_split(source, kind: str, folds: int = 5, seed: int = 0, val_fraction: float = 0.1,
               group_size: int = 5, test_fraction: float = 0.1) -> Split:
    """Dispatch on ``kind`` (``image``, ``object``, ``legacy``)."""
    if kind == "image":
        return make_image_split(source, folds, seed, val_fraction)
    if kind == "object":
        return make_object_split(source, folds, seed, val_fraction, group_size=group_size)
    if kind == "legacy":
        return make_legacy_split(source, test_fraction, val_fraction)
    raise UserError(f"unknown split kind {kind!r}; valid: {', '.join(KINDS)}")


# --------------------------------------------------------------------------------------------
# JSON


def save_split(split: Split, path: str | os.PathLike) -> None:
    """Write ``split`` as JSON (atomically)."""
    atomic_write_json(path, split.to_dict())


def split_from_dict(data, source: str = "<split>") -> Split:
    """Validate a split mapping and build a :class:`Split`.

    Raises:
        UserError: missing or mistyped keys, unknown kind, duplicate ids, overlapping parts in a
            fold, an id in two test parts (image/object kinds), or a wrong ``n_images``.
    """
    def bad(msg: str) -> UserError:
        return UserError(f"{source}: malformed split: {msg}")

    if not isinstance(data, dict):
        raise bad("expected a JSON object")
    kind = data.get("kind")
    if kind not in KINDS:
        raise bad(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise bad(f"seed must be an integer or null, got {seed!r}")
    raw_folds = data.get("folds")
    if not isinstance(raw_folds, list) or not raw_folds:
        raise bad("folds must be a non-empty list")
    folds = []
    tested: dict[str, int] = {}
    for k, rf in enumerate(raw_folds):
        if not isinstance(rf, dict):
            raise bad(f"fold {k} is not an object")
        parts = {}
        for name in ("train", "val", "test"):
            ids = rf.get(name)
            if not isinstance(ids, list) or not all(isinstance(i, str) for i in ids):
                raise bad(f"fold {k}: {name} must be a list of id strings")
            if len(set(ids)) != len(ids):
                raise bad(f"fold {k}: {name} lists an id twice")
            parts[name] = ids
        for a, b in (("train", "val"), ("train", "test"), ("val", "test")):
            common = set(parts[a]) & set(parts[b])
            if common:
                raise bad(f"fold {k}: {a} and {b} overlap ({len(common)} ids, e.g. {min(common)})")
        if kind != "legacy":
            for i in parts["test"]:
                if i in tested:
                    raise bad(f"{i} is in the test part of folds {tested[i]} and {k}")
                tested[i] = k
        folds.append(Fold(tuple(parts["train"]), tuple(parts["val"]), tuple(parts["test"])))
    split = Split(kind=kind, seed=seed, folds=tuple(folds), root=data.get("root"),
                  n_images=0, group_rule=str(data.get("group_rule", "")),
                  warnings=tuple(str(w) for w in data.get("warnings", []) or []),
                  params=dict(data.get("params") or {}))
    n = len(split.all_ids())
    if "n_images" in data and data["n_images"] != n:
        raise bad(f"n_images is {data['n_images']!r} but the folds hold {n} ids")
    return dataclasses.replace(split, n_images=n)


def load_split(path: str | os.PathLike) -> Split:
    """Read and validate a split JSON file (see :func:`split_from_dict`).

    Raises:
        UserError: unreadable file, invalid JSON or a malformed split (naming the file).
    """
    try:
        text = open(path, encoding="utf-8").read()
    except OSError as exc:
        raise UserError(f"{path}: cannot read split file: {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}:{exc.lineno}: not valid JSON: {exc.msg}") from None
    return split_from_dict(data, str(path))


SPLIT_KINDS = ("image", "object", "legacy")


def select_ids(dataset, split: str | None, fold: int = 0, part: str = "test") -> list[str]:
    """Scene ids of ``dataset`` selected by a split part: every scene when ``split`` is None;
    else a split file, or a split kind (``image``/``object``/``legacy``, made on the fly with 5
    folds and seed 0) when no file of that name exists.

    Raises:
        UserError: bad fold/part, or split ids that are not under the dataset's root.
    """
    if split is None or split == "":
        return list(dataset.ids)
    if split in SPLIT_KINDS and not Path(split).exists():
        sp = make_split(dataset, split)
    else:
        sp = load_split(split)
    return check_split_ids(sp, dataset, [fold], part, split)[0]


def check_split_ids(split: Split, dataset, folds, part: str, name) -> list[list[str]]:
    """Each of ``folds``' ``part`` ids, checked to be scenes of ``dataset``.

    Raises:
        UserError: naming the split ``name``, the fold and the first id not under the root.
    """
    known = set(dataset.ids)
    out = []
    for fold in folds:
        ids = split.part(fold, part)
        missing = [i for i in ids if i not in known]
        if missing:
            raise UserError(f"{name}: {len(missing)} split id(s) of fold {fold} {part} are not under "
                            f"{dataset.root} (first: {missing[0]})")
        out.append(ids)
    return out
