"""Where the workers' assessments run: in this process (``local``) or as Ray tasks (``ray``).

Both engines run the same functions (:func:`~ergocap.fleet.worker.assess_worker`, and
:func:`~ergocap.fleet.worker.read_partition` for archive workers) on the same inputs and
hand back :class:`~ergocap.fleet.worker.WorkerOutcome` objects; only the place differs:

- ``local``: one worker after another in the calling process (the embedded default);
- ``ray``: one task per worker, and one task per worker-date-hour partition of an
  archive whose packets the worker's task then receives from Ray's object store, so the
  partitions of a shift are decoded in parallel. Tasks run wherever the cluster has a
  free CPU; their results come back to the driver, which writes every file (a task on
  another node writes nothing there). Recordings must be readable at the same paths on
  every node (a shared file system), as Ray's own file inputs must.

Ray is the optional extra ``fleet``. It binds the machine's network addresses; tests and
benchmarks run it in a loopback-only network namespace (``unshare -n`` then ``ip link
set lo up``; see ``tests/fleet/conftest.py``).
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator, Sequence

from ..errors import UsageError
from ..io.live_archive import archive_partitions
from .manifest import WorkerSpec
from .worker import WorkerOutcome, assess_worker, read_partition

__all__ = ["WorkerJob", "jobs_for", "LocalEngine", "RayEngine", "make_engine", "ray_session", "ray_connect", "import_ray",
           "ENGINES"]

ENGINES = ("local", "ray")


@dataclass(frozen=True)
class WorkerJob:
    """One worker to assess, with the archive partitions its take is read from.

    Attributes
    ----------
    spec : WorkerSpec
    partitions : tuple of tuple of str
        Files of each worker-date-hour partition (archive workers; empty otherwise).
    """

    spec: WorkerSpec
    partitions: tuple[tuple[str, ...], ...] = field(default_factory=tuple)


def jobs_for(workers: Iterable[WorkerSpec]) -> list[WorkerJob]:
    """The jobs of a manifest's workers (an archive worker's partitions listed from the folder)."""
    jobs = []
    for w in workers:
        a = w.archive
        if a is None:
            jobs.append(WorkerJob(w))
            continue
        parts = [x for x in archive_partitions(a.path) if x["worker"] == a.worker
                 and (a.date is None or x["date"] == a.date) and (a.hours is None or x["hour"] in a.hours)]
        jobs.append(WorkerJob(w, tuple(tuple(str(f) for f in x["files"]) for x in parts)))
    return jobs


class LocalEngine:
    """Every job in this process, in manifest order."""

    name = "local"

    def describe(self) -> dict[str, Any]:
        return {"engine": "local", "cpus": 1, "pid": os.getpid()}

    def run(self, jobs: Sequence[WorkerJob]) -> Iterator[WorkerOutcome]:
        """Outcomes in job order."""
        for j in jobs:
            parts = [read_partition(j.spec.archive.path, files) for files in j.partitions] if j.partitions else []
            yield assess_worker(j.spec, *parts)

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        """``[fn(x) for x in items]`` (the engine-neutral map the benchmarks use)."""
        return [fn(x) for x in items]


def import_ray() -> Any:
    """The ``ray`` module, or a :class:`~ergocap.errors.UsageError` saying how to install it."""
    try:
        import ray
    except ImportError:  # the optional extra, not a module of ours
        raise UsageError("--engine ray needs Ray: pip install 'ergocap[fleet]'") from None
    return ray


def ray_connect(address: str | None = None, num_cpus: int | None = None) -> tuple[Any, bool]:
    """Connect to Ray: an already-initialised one as it is, a running cluster (``address``:
    ``"auto"``, ``HOST:PORT``, ``ray://…``), else a new local cluster of ``num_cpus`` CPUs
    (default all). Returns ``(ray, started)``; ``started`` says this call initialised it."""
    ray = import_ray()
    if ray.is_initialized():
        return ray, False
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address is not None:
        ray.init(address=address, **kw)
    else:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # a private local cluster: no usage-stats call home
        ray.init(num_cpus=num_cpus, **kw)
    return ray, True


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """Ray for the duration of a block (:func:`ray_connect`); a cluster it started is shut down
    at the end, one already initialised (a test's shared cluster) is left running.

    Yields
    ------
    module
        The ``ray`` module.
    """
    ray, started = ray_connect(address, num_cpus)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


class RayEngine:
    """Jobs as Ray tasks (see the module docstring); use inside :func:`ray_session`.

    Parameters
    ----------
    ray : module
        The connected ``ray`` module (from :func:`ray_session`).
    """

    name = "ray"

    def __init__(self, ray: Any) -> None:
        self.ray = ray
        self._assess = ray.remote(assess_worker)
        self._read = ray.remote(read_partition)

    def describe(self) -> dict[str, Any]:
        r = self.ray.cluster_resources()
        return {"engine": "ray", "ray": self.ray.__version__, "cpus": int(r.get("CPU", 0)),
                "nodes": len([n for n in self.ray.nodes() if n.get("Alive")])}

    def run(self, jobs: Sequence[WorkerJob]) -> Iterator[WorkerOutcome]:
        """Outcomes as tasks finish (any order)."""
        pending = []
        for j in jobs:
            folder = str(j.spec.archive.path) if j.spec.archive is not None else None
            parts = [self._read.remote(folder, list(files)) for files in j.partitions]
            pending.append(self._assess.remote(j.spec, *parts))  # refs as arguments: resolved in the task
        while pending:
            done, pending = self.ray.wait(pending, num_returns=1)
            for ref in done:
                yield self.ray.get(ref)

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        """``[fn(x) for x in items]`` as one Ray task per item, results in item order."""
        task = self.ray.remote(fn)
        return self.ray.get([task.remote(x) for x in items])


def make_engine(name: str, ray_module: Any = None) -> LocalEngine | RayEngine:
    """An engine by name (``ray`` needs the connected module from :func:`ray_session`)."""
    if name == "local":
        return LocalEngine()
    if name == "ray":
        if ray_module is None:
            raise UsageError("the ray engine runs inside ray_session()")
        return RayEngine(ray_module)
    raise UsageError(f"--engine {name!r}: expected one of {', '.join(ENGINES)}")
