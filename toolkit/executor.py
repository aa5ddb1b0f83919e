"""One executor seam behind every per-scene batch command: a local process pool or Ray.

``synth``, ``convert``, ``plan`` and ``eval --planner`` hand their per-scene work to
:func:`map_ordered`, which runs ``fn(shared, item)`` for every item and yields the results in item
order, as soon as each next one is finished (streaming: nothing waits for the whole batch), while
one tqdm bar counts finished tasks in any order::

    spec = ExecutorSpec("ray", workers=2, address="auto")
    for result in map_ordered(convert_item, items, shared=common, spec=spec,
                              on_error=lambda item, reason: {"status": "skipped", "reason": reason}):
        ...

Executors (:class:`ExecutorSpec`, ``--executor local|ray`` and ``--address`` on the commands):

* ``local`` (default): ``workers`` processes (``concurrent.futures.ProcessPoolExecutor``); with
  ``workers <= 1`` (or a single item) everything runs in this process.
* ``ray``: one Ray task per item (1 CPU each). Without ``address`` a private local Ray is
  started with ``workers`` CPUs on 127.0.0.1 and stopped afterwards; with ``address`` (``auto``,
  ``HOST:PORT`` or ``ray://HOST:PORT``) an existing cluster is joined and every CPU of it is used
  (``workers`` is then ignored). An already connected driver (``ray.init`` done by the caller) is
  reused and left connected. Each node must have grasptk installed and see the input and output
  folders at the same paths (a shared file system): tasks read scenes from and write files to paths.

Shared inputs: ``shared`` (configs, class maps, anything common to all items) is sent once: to
each local worker at its start, and into Ray's object store once (``ray.put``) from where every
task reads it. Items stay small (a scene's paths, an image id). Per-worker state such as a loaded
planner model goes through :func:`worker_cache`: built on a worker's first task, reused by all its
later tasks (Ray reuses its worker processes, so the same holds on a cluster).

Faults, the same for both executors:

* a task that raises is that item's error: ``on_error(item, reason)`` gives its result (the
  reason names the exception and where it was raised); the batch goes on.
* a task whose worker process dies (killed, out of memory, node lost) is run again, up to
  ``max_retries`` times (default :data:`DEFAULT_MAX_RETRIES` = 2, so 3 attempts in all); after that
  it is reported through ``on_error`` with a reason starting ``worker died``. Ray names the task
  whose worker died; a local pool only says that it broke, so the tasks lost with it are run again
  one at a time: the task that kills its worker keeps dying and spends its retries, a task that
  was merely in flight with it finishes on its rerun.
* Ctrl-C (KeyboardInterrupt) cancels what has not started, lets running tasks finish their
  (atomically written) item (local workers; the Ray tasks in flight, at most two per CPU, up to
  30 s: cancelling them can abort the driver inside Ray 2.60), stops a Ray started here, and
  re-raises so the caller can write what it has (``convert`` writes a manifest marked
  interrupted; re-running resumes).
* Killed outright (SIGKILL, out of memory), this process takes its local workers with it: each
  watches its parent (:func:`exit_with_parent`) and exits within :data:`PARENT_POLL_S`. Ray's
  own processes are Ray's: a private Ray started here goes with its driver (measured with Ray
  2.60: the raylet, GCS and workers within 2 s of a SIGKILL, its dashboard and runtime-env agents
  within about 70 s), a joined cluster stays up and drops the dead driver's tasks.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from toolkit.errors import UserError

__all__ = ["EXECUTORS", "DEFAULT_MAX_RETRIES", "RAY_INSTALL_HINT", "ExecutorSpec", "ExecutorStats",
           "map_ordered", "worker_cache", "describe_exception", "add_executor_args",
           "executor_from_args", "require_ray", "connect_ray", "session", "loopback_ray_env"]

EXECUTORS = ("local", "ray")
#: times a task whose worker died is run again before it is reported
DEFAULT_MAX_RETRIES = 2
RAY_INSTALL_HINT = ('the ray executor needs Ray, which is not installed: pip install "grasptk[ray]" '
                    '(or pip install "ray[default,tune]==2.60.0")')
#: the remote function's name; Ray titles a busy worker process ``ray::grasptk_task``
RAY_TASK_NAME = "grasptk_task"


@dataclass(frozen=True)
class ExecutorSpec:
    """Which executor runs a batch.

    Attributes:
        kind: ``local`` or ``ray``.
        workers: local processes, or the CPUs of the private local Ray (``ray`` without address).
        address: Ray cluster to join (``auto``, ``HOST:PORT``, ``ray://HOST:PORT``); None starts
            a private local Ray.
        max_retries: runs again of a task whose worker process died.
    """

    kind: str = "local"
    workers: int = 1
    address: str | None = None
    max_retries: int = DEFAULT_MAX_RETRIES

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise UserError(f"unknown executor {self.kind!r}; valid: {', '.join(EXECUTORS)}")
        if int(self.workers) < 1:
            raise UserError(f"--workers must be >= 1, got {self.workers}")
        if self.address and self.kind != "ray":
            raise UserError("--address needs --executor ray")
        if int(self.max_retries) < 0:
            raise UserError(f"max_retries must be >= 0, got {self.max_retries}")

    def describe(self) -> str:
        """One line for logs and manifests, e.g. ``ray (auto)`` or ``local (2 workers)``."""
        if self.kind == "ray":
            return f"ray ({self.address})" if self.address else f"ray (local, {self.workers} CPU(s))"
        return f"local ({self.workers} worker(s))"


@dataclass
class ExecutorStats:
    """What a :func:`map_ordered` call did (filled while it runs).

    Attributes:
        executor: :meth:`ExecutorSpec.describe` of the executor used.
        n_tasks: items submitted.
        n_errors: items whose result came from ``on_error`` (raised, or worker died too often).
        n_worker_deaths: task attempts lost with their worker process (each was retried or reported).
        pids: process ids that ran tasks, with the number of tasks each ran.
        loads: :func:`worker_cache` key -> times it was built during this call (over all workers).
        nodes: Ray nodes alive (0 for local).
        node_tasks: Ray node id -> tasks it ran (empty for local).
    """

    executor: str = ""
    n_tasks: int = 0
    n_errors: int = 0
    n_worker_deaths: int = 0
    pids: dict[int, int] = field(default_factory=dict)
    loads: dict[str, int] = field(default_factory=dict)
    nodes: int = 0
    node_tasks: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        """One line: where the tasks ran, retries and errors."""
        line = f"{self.executor}; {self.n_tasks} task(s) on {len(self.pids)} worker process(es)"
        if self.node_tasks:
            line += f" on {len(self.node_tasks)} node(s)"
        if self.n_worker_deaths:
            line += f"; {self.n_worker_deaths} attempt(s) lost with their worker"
        if self.n_errors:
            line += f"; {self.n_errors} task(s) failed"
        return line


# --------------------------------------------------------------------------------------------
# worker side


_CACHE: dict[Any, Any] = {}
_LOADED: list[str] = []  # keys built in this process, in order (tasks report what they added)
_INITIALISED: set[Any] = set()


def worker_cache(key: Any, factory: Callable[[], Any]) -> Any:
    """A per-process object built once: ``factory()`` on the first call with ``key``, then reused.

    Use it for planner models, indexed datasets and the like, so each worker loads them once, not
    once per scene. Keys must be hashable; their ``repr`` names them in :attr:`ExecutorStats.loads`.
    """
    if key not in _CACHE:
        _CACHE[key] = factory()
        _LOADED.append(repr(key))
    return _CACHE[key]


def describe_exception(exc: BaseException) -> str:
    """``"ValueError: bad thing (at file.py:12)"``: the exception and the line that raised it."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _run_one(fn: Callable, shared: Any, item: Any, initializer: Callable | None) -> tuple:
    """Run ``fn(shared, item)``; return ``(ok, value_or_reason, pid, keys_loaded)``; never raises
    for an ``Exception`` (KeyboardInterrupt and the like pass)."""
    if initializer is not None and initializer not in _INITIALISED:
        initializer()
        _INITIALISED.add(initializer)
    before = len(_LOADED)
    try:
        out = (True, fn(shared, item))
    except Exception as exc:  # one bad item must not stop a batch
        out = (False, describe_exception(exc))
    return (*out, os.getpid(), _LOADED[before:])


# local pool workers keep the batch's function and shared input from their start
_LOCAL: dict[str, Any] = {}


#: how often a local worker checks that the process that started it is alive (seconds)
PARENT_POLL_S = 0.2


def exit_with_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> None:
    """End this process as soon as ``parent_pid`` is no longer its parent (the parent died, even by
    SIGKILL, and this process was handed to init): a daemon thread polls ``os.getppid()``. A pool
    worker otherwise waits forever on its task queue, holding its memory."""
    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="grasptk-exit-with-parent", daemon=True).start()


def _local_init(fn: Callable, shared: Any, initializer: Callable | None, parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    exit_with_parent(parent_pid)
    _LOCAL.update(fn=fn, shared=shared, initializer=initializer)


def _local_task(item: Any) -> tuple:
    return _run_one(_LOCAL["fn"], _LOCAL["shared"], item, _LOCAL["initializer"])


def grasptk_task(fn: Callable, shared: Any, item: Any, initializer: Callable | None) -> tuple:
    """The Ray task (named so that a busy worker process is titled ``ray::grasptk_task``); the
    outcome of :func:`_run_one` plus the node id."""
    import ray

    return (*_run_one(fn, shared, item, initializer), ray.get_runtime_context().get_node_id())


# --------------------------------------------------------------------------------------------
# driver side


class _Collector:
    """Turns finished attempts (any order) into ordered results, feeding the bar and the stats."""

    def __init__(self, items: list, on_error: Callable | None, stats: ExecutorStats, bar) -> None:
        self.items, self.on_error, self.stats, self.bar = items, on_error, stats, bar
        self.done: dict[int, Any] = {}
        self.next = 0

    def outcome(self, index: int, outcome: tuple) -> None:
        ok, value, pid, loaded, *node = outcome
        self.stats.pids[pid] = self.stats.pids.get(pid, 0) + 1
        for n in node:
            self.stats.node_tasks[n] = self.stats.node_tasks.get(n, 0) + 1
        for key in loaded:
            self.stats.loads[key] = self.stats.loads.get(key, 0) + 1
        self._store(index, value if ok else self._error(index, value))

    def failed(self, index: int, reason: str) -> None:
        self._store(index, self._error(index, reason))

    def _error(self, index: int, reason: str):
        self.stats.n_errors += 1
        if self.on_error is None:
            raise RuntimeError(f"task {index} failed: {reason}")
        return self.on_error(self.items[index], reason)

    def _store(self, index: int, value: Any) -> None:
        self.done[index] = value
        self.bar.update(1)

    def ready(self) -> Iterator[Any]:
        while self.next in self.done:
            yield self.done.pop(self.next)
            self.next += 1


def map_ordered(fn: Callable[[Any, Any], Any], items: Iterable, shared: Any = None,
                spec: ExecutorSpec | None = None, on_error: Callable[[Any, str], Any] | None = None,
                progress: bool = False, desc: str = "", unit: str = "scene", leave: bool = True,
                start_method: str | None = None, initializer: Callable[[], None] | None = None,
                stats: ExecutorStats | None = None) -> Iterator[Any]:
    """Yield ``fn(shared, item)`` for every item, in item order, on the chosen executor.

    Args:
        fn: a module-level (picklable) function ``(shared, item) -> result``.
        items: the work, one item per task (small: ids, paths).
        shared: the input common to all tasks, sent once per worker / object store.
        spec: the executor (default: local, in this process).
        on_error: ``(item, reason) -> result`` for a task that raised or lost its worker too often;
            None re-raises such a failure as RuntimeError (the batch stops).
        progress: show a tqdm bar (stderr) counting finished tasks.
        desc, unit, leave: the bar's label, unit and whether it stays after the run.
        start_method: local pool's multiprocessing start method (None = the platform default).
        initializer: called once in each worker process (not in this process) before its first task.
        stats: filled with what ran where (see :class:`ExecutorStats`).

    Yields:
        The results, ``len(items)`` of them, in item order.

    Raises:
        UserError: ``ray`` chosen but not installed (one line saying how to install it), or the
            cluster cannot be reached.
    """
    from tqdm import tqdm

    spec = spec or ExecutorSpec()
    items = list(items)
    stats = stats if stats is not None else ExecutorStats()
    stats.executor, stats.n_tasks = spec.describe(), len(items)
    bar = tqdm(total=len(items), desc=desc or None, unit=unit, disable=not progress, leave=leave)
    collect = _Collector(items, on_error, stats, bar)
    try:
        if not items:
            return
        if spec.kind == "ray":
            yield from _run_ray(fn, items, shared, spec, initializer, collect)
        elif spec.workers <= 1 or len(items) <= 1:
            stats.executor = "local (in process)"
            for index, item in enumerate(items):
                collect.outcome(index, _run_one(fn, shared, item, None))
                yield from collect.ready()
        else:
            yield from _run_local(fn, items, shared, spec, start_method, initializer, collect)
    finally:
        bar.close()


def _run_local(fn, items, shared, spec: ExecutorSpec, start_method, initializer, collect: _Collector):
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context(start_method) if start_method else mp.get_context()
    workers = min(int(spec.workers), len(items))
    window = 4 * workers
    attempts = [0] * len(items)
    queue = list(range(len(items)))[::-1]  # pop() takes the lowest index first

    def new_pool():
        return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_local_init,
                                   initargs=(fn, shared, initializer, os.getpid()))

    pool = new_pool()
    running: dict = {}
    suspects: list[int] = []  # lost with a dead pool: run again one at a time, so a death is theirs
    try:
        while queue or running or suspects:
            if suspects:
                if not running:
                    index = suspects.pop(0)
                    attempts[index] += 1
                    running[pool.submit(_local_task, items[index])] = index
            else:
                while queue and len(running) < window:
                    index = queue.pop()
                    attempts[index] += 1
                    running[pool.submit(_local_task, items[index])] = index
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            lost: list[int] = []
            for fut in finished:
                index = running.pop(fut)
                try:
                    collect.outcome(index, fut.result())
                except BrokenProcessPool:
                    lost.append(index)
                except Exception as exc:  # the item or its result could not be sent between processes
                    collect.failed(index, describe_exception(exc))
            if lost:  # every task still in the dead pool ends: with its result, or lost with it
                wait(running)
                for fut, index in running.items():
                    if fut.exception() is None:
                        collect.outcome(index, fut.result())
                    else:
                        lost.append(index)
                running.clear()
                for index in sorted(lost):
                    _lost(index, attempts, spec, suspects, collect, "a worker process ended abruptly")
                pool.shutdown(wait=True, cancel_futures=True)
                pool = new_pool()
            yield from collect.ready()
    finally:
        # normal end, Ctrl-C or a closed generator: drop what has not started, let running tasks
        # finish their item (atomic writes), then the workers exit
        pool.shutdown(wait=True, cancel_futures=True)


def _lost(index: int, attempts: list[int], spec: ExecutorSpec, again: list[int], collect: _Collector,
          why: str) -> None:
    """A task's worker died: put it on ``again`` (run next), or report it once its retries are spent."""
    collect.stats.n_worker_deaths += 1
    if attempts[index] <= spec.max_retries:
        again.append(index)
    else:
        collect.failed(index, f"worker died ({why}); tried {attempts[index]} time(s)")


# --------------------------------------------------------------------------------------------
# Ray


def require_ray():
    """``import ray``, or the one-line UserError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError(RAY_INSTALL_HINT) from None
    return ray


def loopback_ray_env() -> dict[str, str]:
    """Environment that keeps a single-machine Ray on 127.0.0.1 with authentication off (the
    setting for a private local Ray and for tests; a real cluster uses its token instead)."""
    return {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_MODE": "disabled"}


def connect_ray(spec: ExecutorSpec, runtime_env: dict | None = None) -> bool:
    """Connect this process to Ray as ``spec`` says; True when this call started it (stop it after).

    An already connected process is left as it is (``runtime_env`` then does not apply).

    Raises:
        UserError: Ray missing (the install line), or the cluster at ``spec.address`` unreachable.
    """
    ray = require_ray()
    if ray.is_initialized():
        return False
    quiet = {"logging_level": "WARNING", "log_to_driver": False, "runtime_env": runtime_env}
    try:
        if spec.address:
            ray.init(address=spec.address, **quiet)
        else:
            for key, value in loopback_ray_env().items():
                os.environ.setdefault(key, value)
            # address="local": a new private instance, never a cluster that happens to run here
            ray.init(address="local", num_cpus=int(spec.workers), include_dashboard=False, **quiet)
    except ConnectionError as exc:
        raise UserError(f"--address {spec.address}: cannot reach a Ray cluster "
                        f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
    return True


@contextlib.contextmanager
def session(spec: ExecutorSpec | None):
    """Keep one Ray connection over several :func:`map_ordered` calls (a no-op for ``local``).

    ``with session(spec): ...`` starts or joins Ray once, so a command that runs many batches
    (``eval``: planners x folds) does not start a private Ray per batch; stopped at the end if
    started here.
    """
    started = spec is not None and spec.kind == "ray" and connect_ray(spec)
    try:
        yield
    finally:
        if started:
            require_ray().shutdown()


def _run_ray(fn, items, shared, spec: ExecutorSpec, initializer, collect: _Collector):
    ray = require_ray()
    started = connect_ray(spec)
    refs: dict = {}
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        collect.stats.nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        collect.stats.executor = f"{spec.describe()}: {collect.stats.nodes} node(s), {cpus} CPU(s)"
        remote = ray.remote(num_cpus=1, max_retries=0)(grasptk_task)  # retries are ours (see _lost)
        shared_ref = ray.put(shared)
        window = max(2, 2 * cpus)
        attempts = [0] * len(items)
        queue = list(range(len(items)))[::-1]
        while queue or refs:
            while queue and len(refs) < window:
                index = queue.pop()
                attempts[index] += 1
                refs[remote.remote(fn, shared_ref, items[index], initializer)] = index
            finished, _ = ray.wait(list(refs), num_returns=1)
            for ref in finished:
                index = refs.pop(ref)
                try:
                    collect.outcome(index, ray.get(ref))
                except ray.exceptions.RayError as exc:  # worker/node died, object lost
                    first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                    _lost(index, attempts, spec, queue, collect, f"{type(exc).__name__}: {first[:200]}")
            yield from collect.ready()
    finally:
        if refs:  # Ctrl-C or an error on this side: let the tasks in flight (at most the window)
            # finish, so a worker killed at the driver's exit leaves no temp file. Not ray.cancel:
            # cancelling a task whose reply is arriving aborts the driver inside Ray 2.60
            # ("Tried to complete task that was not pending"), before the caller's manifest is written.
            ray.wait(list(refs), num_returns=len(refs), timeout=30.0)
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------------------------
# command-line helpers (one place for every batch command)


def add_executor_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--executor local|ray`` and ``--address`` (the command keeps its own ``--workers``)."""
    g = parser.add_argument_group("executor (where per-scene tasks run)")
    g.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local: a process pool of --workers (default); ray: Ray tasks (pip install 'grasptk[ray]')")
    g.add_argument("--address", default=None, metavar="auto|HOST:PORT|ray://HOST:PORT",
                   help="with --executor ray: the cluster to join (every CPU of it is used); "
                        "default: start a local Ray with --workers CPUs")


def executor_from_args(args: argparse.Namespace, workers: int | None = None) -> ExecutorSpec:
    """The :class:`ExecutorSpec` of a command's ``--executor``/``--address``/``--workers``."""
    kind = getattr(args, "executor", None) or "local"
    spec = ExecutorSpec(kind, int(workers if workers is not None else getattr(args, "workers", 1) or 1),
                        getattr(args, "address", None))
    if kind == "ray":
        require_ray()  # fail before any work with the install line
    return spec
