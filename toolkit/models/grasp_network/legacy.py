"""Read a legacy whole-model torch pickle without its authors' code, and refuse anything else.

The published GR-ConvNet checkpoints are ``torch.save(model)`` files in torch's legacy (non-zip)
serialisation: five consecutive records (magic number, protocol version, system info, the pickled
module tree whose tensors point at storages through persistent ids, the list of storage keys),
followed by each storage's raw bytes (an int64 element count, then the little-endian data).

A pickle is code: unpickling calls whatever globals it names. :class:`RestrictedUnpickler`
resolves only

* ``collections.OrderedDict`` (module attribute dictionaries);
* torch's tensor-rebuild functions ``torch._utils._rebuild_tensor_v2`` / ``_rebuild_parameter``,
  replaced here by numpy builders (torch is not imported);
* storage classes ``torch.<Type>Storage`` (a dtype tag in a persistent id);
* module classes under ``torch.nn.modules.`` and the authors' ``inference.models.`` package,
  replaced by :class:`AttributeHolder` (an inert object that only stores its pickled ``__dict__``).

Every other global (``os.system``, ``builtins.eval``, ``subprocess.Popen``, ...) raises
:class:`~toolkit.errors.InputFileError` before anything is called. Truncated, foreign and
inconsistent files get the same one-line error.

numpy only; :func:`read_legacy_module` returns arrays and plain data.
"""

from __future__ import annotations

import io
import pickle
import struct
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolkit.errors import InputFileError

__all__ = ["AttributeHolder", "LegacyModule", "RestrictedUnpickler", "read_legacy_module"]

#: torch's legacy-format magic number and protocol version.
LEGACY_MAGIC = 0x1950A86A20F9469CFC6C
LEGACY_PROTOCOL = 1001

#: ``torch.<name>`` storage classes -> numpy dtype (little-endian).
STORAGE_DTYPES = {
    "FloatStorage": "<f4", "DoubleStorage": "<f8", "HalfStorage": "<f2", "LongStorage": "<i8",
    "IntStorage": "<i4", "ShortStorage": "<i2", "CharStorage": "i1", "ByteStorage": "u1",
    "BoolStorage": "?",
}

#: Module namespaces whose classes become :class:`AttributeHolder` (they are never imported).
HOLDER_MODULE_PREFIXES = ("torch.nn.modules.", "inference.models.")

#: Largest storage accepted, in elements (a bound against tampered counts).
MAX_STORAGE_ELEMENTS = 1 << 28


class AttributeHolder:
    """Stand-in for a pickled module class: keeps the pickled attributes, runs no code."""

    _class_path = "?"

    def __setstate__(self, state) -> None:
        if not isinstance(state, dict):
            raise pickle.UnpicklingError(f"{self._class_path}: unexpected state {type(state).__name__}")
        self.__dict__.update(state)


@dataclass(frozen=True)
class _StorageTag:
    """What a ``torch.<Type>Storage`` global resolves to: its numpy dtype."""

    name: str
    dtype: str


@dataclass
class _Storage:
    key: str
    dtype: str
    numel: int
    data: np.ndarray | None = None


@dataclass
class _PendingTensor:
    """A tensor whose storage bytes come after the pickle; resolved by :func:`read_legacy_module`."""

    storage: _Storage
    offset: int
    size: tuple[int, ...]
    stride: tuple[int, ...]

    def resolve(self) -> np.ndarray:
        flat = self.storage.data
        if not self.size:
            return np.array(flat[self.offset]).copy()
        last = self.offset + sum((s - 1) * st for s, st in zip(self.size, self.stride) if s > 0)
        if self.offset < 0 or last >= len(flat) or any(st < 0 for st in self.stride):
            raise ValueError(f"tensor view outside its storage ({self.storage.key})")
        item = flat.itemsize
        view = np.lib.stride_tricks.as_strided(flat[self.offset:], shape=self.size,
                                               strides=tuple(st * item for st in self.stride))
        return np.ascontiguousarray(view)


def _rebuild_tensor_v2(storage, storage_offset, size, stride, *_ignored):
    if not isinstance(storage, _Storage):
        raise pickle.UnpicklingError("tensor without a storage")
    return _PendingTensor(storage, int(storage_offset), tuple(int(s) for s in size),
                          tuple(int(s) for s in stride))


def _rebuild_parameter(data, *_ignored):
    return data


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickler for torch's legacy module pickles that resolves only the globals listed in the
    module docstring; storages are collected in :attr:`storages` (key -> dtype, element count)."""

    def __init__(self, file) -> None:
        super().__init__(file)
        self.storages: dict[str, _Storage] = {}

    def find_class(self, module: str, name: str):
        path = f"{module}.{name}"
        if (module, name) == ("collections", "OrderedDict"):
            return OrderedDict
        if module == "torch._utils" and name == "_rebuild_tensor_v2":
            return _rebuild_tensor_v2
        if module == "torch._utils" and name == "_rebuild_parameter":
            return _rebuild_parameter
        if module == "torch" and name in STORAGE_DTYPES:
            return _StorageTag(name, STORAGE_DTYPES[name])
        if module.startswith(HOLDER_MODULE_PREFIXES) and name.isidentifier() and name[:1].isupper():
            return type(name, (AttributeHolder,), {"_class_path": path, "__module__": __name__})
        raise pickle.UnpicklingError(f"refused global {path} (a checkpoint may only hold tensors and "
                                     "module attributes; a pickle is code)")

    def persistent_load(self, pid):
        if not isinstance(pid, tuple) or not pid:
            raise pickle.UnpicklingError(f"unexpected persistent id {pid!r}")
        kind = pid[0].decode("ascii") if isinstance(pid[0], bytes) else pid[0]
        if kind == "module" and len(pid) >= 2:  # (module, class, source file, source): class only
            return pid[1]
        if kind == "storage" and len(pid) == 6:
            tag, key, _location, numel, view = pid[1:]
            if not isinstance(tag, _StorageTag) or view is not None:
                raise pickle.UnpicklingError("unsupported storage record")
            key = str(key)
            numel = int(numel)
            if not 0 <= numel <= MAX_STORAGE_ELEMENTS:
                raise pickle.UnpicklingError(f"storage {key}: implausible size {numel}")
            st = self.storages.setdefault(key, _Storage(key, tag.dtype, numel))
            if st.dtype != tag.dtype or st.numel != numel:
                raise pickle.UnpicklingError(f"storage {key}: inconsistent records")
            return st
        raise pickle.UnpicklingError(f"unexpected persistent id kind {kind!r}")


@dataclass
class LegacyModule:
    """What a legacy whole-model pickle holds, as plain data.

    Attributes:
        class_path: the top module's class (``inference.models.grconvnet3.GenerativeResnet``).
        state: ``{dotted name: array}`` of every module's ``_parameters`` and ``_buffers``, in the
            pickle's order (torch ``state_dict`` names).
        modules: ``{dotted name: {"class": path, attribute: value}}`` for every module (plain
            attributes only: kernel sizes, strides, paddings, dropout ``p``, ...).
    """

    class_path: str
    state: dict[str, np.ndarray] = field(default_factory=dict)
    modules: dict[str, dict] = field(default_factory=dict)


_PLAIN = (bool, int, float, str, type(None))


def _plain(value):
    if isinstance(value, _PLAIN):
        return value
    if isinstance(value, tuple | list) and all(isinstance(v, _PLAIN) for v in value):
        return list(value)
    return None


def _walk(holder, prefix: str, out: LegacyModule) -> None:
    d = holder.__dict__
    info = {"class": getattr(holder, "_class_path", "?")}
    info.update({k: v for k, v in ((k, _plain(v)) for k, v in d.items() if not k.startswith("_"))
                 if v is not None})
    out.modules[prefix.rstrip(".") or "."] = info
    for group in ("_parameters", "_buffers"):
        for name, t in (d.get(group) or {}).items():
            if t is None:
                continue
            if not isinstance(t, _PendingTensor):
                raise pickle.UnpicklingError(f"{prefix}{name}: not a tensor")
            out.state[prefix + name] = t
    for name, child in (d.get("_modules") or {}).items():
        if child is None:
            continue
        if not isinstance(child, AttributeHolder):
            raise pickle.UnpicklingError(f"{prefix}{name}: not a module")
        _walk(child, f"{prefix}{name}.", out)


def _read_storages(f: io.BufferedReader, keys, storages: dict[str, _Storage]) -> None:
    for key in keys:
        st = storages.get(str(key))
        if st is None:
            raise ValueError(f"storage {key} listed but never used")
        head = f.read(8)
        if len(head) != 8:
            raise ValueError("file ends inside the storage data (truncated)")
        (numel,) = struct.unpack("<q", head)
        if numel != st.numel:
            raise ValueError(f"storage {key}: {numel} elements on disk, {st.numel} in the pickle")
        nbytes = numel * np.dtype(st.dtype).itemsize
        raw = f.read(nbytes)
        if len(raw) != nbytes:
            raise ValueError("file ends inside the storage data (truncated)")
        st.data = np.frombuffer(raw, dtype=st.dtype)


def read_legacy_module(path: str | Path) -> LegacyModule:
    """Parameters, buffers and layer attributes of a legacy ``torch.save(model)`` file.

    Args:
        path: the checkpoint.

    Returns:
        :class:`LegacyModule` (numpy arrays; no torch import, no code from the file run).

    Raises:
        InputFileError: missing, truncated, foreign (not a legacy torch pickle), tampered (a
            refused global, inconsistent storages, trailing bytes) or not a module.
    """
    p = Path(path)
    try:
        with open(p, "rb") as f:
            try:
                magic = pickle.load(f) if f.peek(1)[:1] == b"\x80" else None
            except Exception:  # noqa: BLE001 - any failure here means "not this format"
                magic = None
            if magic != LEGACY_MAGIC:
                raise InputFileError(p, "not a legacy torch checkpoint (no legacy magic number; a zip "
                                     "checkpoint or another file)")
            if pickle.load(f) != LEGACY_PROTOCOL:
                raise ValueError("unsupported legacy protocol version")
            sys_info = pickle.load(f)
            if not isinstance(sys_info, dict) or not sys_info.get("little_endian", False):
                raise ValueError("not a little-endian legacy checkpoint")
            unpickler = RestrictedUnpickler(f)
            root = unpickler.load()
            keys = pickle.load(f)
            if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys):
                raise ValueError("bad storage key list")
            _read_storages(f, keys, unpickler.storages)
            if f.read(1):
                raise ValueError("trailing bytes after the storage data (tampered)")
    except OSError as exc:
        raise InputFileError(p, f"cannot read: {exc.strerror or exc}") from None
    except InputFileError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, KeyError,
            IndexError, struct.error, MemoryError, RecursionError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if isinstance(exc, EOFError):
            msg = "file ends early (truncated)"
        raise InputFileError(p, f"not a readable checkpoint: {msg}") from None
    if not isinstance(root, AttributeHolder):
        raise InputFileError(p, "the pickle does not hold a module")
    out = LegacyModule(class_path=root._class_path)
    try:
        _walk(root, "", out)
        out.state = {k: t.resolve() for k, t in out.state.items()}
    except (pickle.UnpicklingError, ValueError) as exc:
        raise InputFileError(p, f"not a readable checkpoint: {exc}") from None
    return out
