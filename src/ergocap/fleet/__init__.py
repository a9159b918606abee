"""Many workers at once: ``ergocap fleet assess`` over a manifest or a Parquet shift archive.

One worker's assessment is the ``assess`` command's own path
(:func:`~ergocap.fleet.worker.assess_worker`); an engine decides where it runs — this
process (``local``) or Ray tasks (``ray``, the optional extra ``fleet``) — and
:func:`~ergocap.fleet.run.assess_fleet` writes each worker's JSON and report and the
fleet page (verdict per worker, time in red, ranking).
"""

from .engines import ENGINES, LocalEngine, RayEngine, WorkerJob, jobs_for, make_engine, ray_session
from .manifest import ArchiveSource, FleetManifest, WorkerSpec, load_manifest, manifest_from_dict
from .page import fleet_table, write_fleet_page
from .run import FleetResult, assess_fleet
from .worker import WorkerOutcome, assess_worker, read_partition, time_in_red

__all__ = [
    "ENGINES", "LocalEngine", "RayEngine", "WorkerJob", "jobs_for", "make_engine", "ray_session",
    "ArchiveSource", "FleetManifest", "WorkerSpec", "load_manifest", "manifest_from_dict",
    "fleet_table", "write_fleet_page", "FleetResult", "assess_fleet",
    "WorkerOutcome", "assess_worker", "read_partition", "time_in_red",
]
