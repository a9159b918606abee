"""Fixtures of the fleet tests: a body calibration, the workers' takes, and Ray in a loopback-only network namespace.

Ray binds the machine's external address whatever it is told (upstream behaviour), so
its tests run it where there is none: the test module's thread moves into a new network
namespace that has only ``lo`` (``unshare(CLONE_NEWNET)``, then ``ip link set lo up`` —
what ``unshare -n bash -c 'ip link set lo up && …'`` does for a shell; one namespace for
the session, entered again by each module), starts one cluster for the whole module (it
takes ~10 s), and moves back when the module is done.
The processes Ray starts, and every command a test runs meanwhile (``ergocap fleet
assess --engine ray --ray-address …``), are in that namespace too.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.conftest import SHARED_DATA

REPO = Path(__file__).resolve().parents[2]
EX = REPO / "examples" / "upperlimb_imu_optical"
T = EX / "trials"
FIXTURE_TRIAL = REPO / "tests" / "fixtures" / "upperlimb_imu_optical"
#: The single-joint movements and the drinking task of ../shared (never used to calibrate).
SHARED_TRIALS = ("11_elbowFlexion", "12_elbowProtation", "13_shoulderFlexion", "14_shoulderAbduction",
                 "15_shoulderRotation", "16_wristFlexion", "17_wristDeviation", "18_drinking")
CLONE_NEWNET = 0x40000000


@pytest.fixture(scope="session")
def calibration_file(tmp_path_factory) -> Path:
    """The bundled example's body calibration (N-pose + the four functional trials), as a file."""
    from ergocap.pipeline import Pipeline

    p = Pipeline.from_files(EX / "suit.toml")
    cal = p.calibrate({"npose": (T / "01_N_cali", (0.0, 1.0))},
                      {"elbow_flexion": T / "02_eFlexCali", "elbow_pronation": T / "03_eProCali",
                       "wrist_flexion": T / "04_wFlexCali", "wrist_deviation": T / "05_wDevCali"})
    out = tmp_path_factory.mktemp("calibration") / "calibration.json"
    cal.save(out)
    return out


def shared_trials() -> list[Path]:
    """Trials 11-18 of ../shared/data/upperlimb_imu_optical, or skip."""
    d = SHARED_DATA / "upperlimb_imu_optical" / "trials"
    if not d.is_dir():
        pytest.skip(f"../shared/data not found ({SHARED_DATA.resolve()}): the unseen-trials check needs trials 11-18")
    return [d.resolve() / n for n in SHARED_TRIALS]


def bundled_trials() -> list[Path]:
    """Takes the repository holds that the calibration was not made from."""
    return [T / "18_drinking", FIXTURE_TRIAL]


def write_manifest(path: Path, trials: list[Path], calibration: Path, names: list[str] | None = None) -> Path:
    """A manifest of one worker per take, absolute paths, every worker on the example's suit and task."""
    names = names or [t.name.split("_")[0] if t.name[:2].isdigit() else t.name for t in trials]
    lines = ["[defaults]", f'suit = "{EX / "suit.toml"}"', f'calibration = "{calibration}"',
             f'task = "{EX / "drinking_task.toml"}"', ""]
    for n, t in zip(names, trials):
        lines += ["[[workers]]", f'name = "w{n}"', f'recording = "{t}"', ""]
    path.write_text("\n".join(lines))
    return path


class _Netns:
    """A loopback-only network namespace the calling thread enters and leaves (setns), for the session.

    One namespace for every Ray module, not one per module: the Ray driver's own threads
    (gRPC's) are started in the namespace the first cluster ran in and stay there; a
    second cluster in another namespace would be unreachable from them (its GCS "never
    becomes available").
    """

    def __init__(self) -> None:
        self.libc = ctypes.CDLL(None, use_errno=True)
        self.home = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
        if self.libc.unshare(CLONE_NEWNET) != 0:
            e = ctypes.get_errno()
            os.close(self.home)
            pytest.skip(f"cannot make a network namespace for Ray (unshare: {os.strerror(e)}); run as root, as CI does")
        self.ns = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
        subprocess.run([shutil.which("ip") or "/usr/sbin/ip", "link", "set", "lo", "up"], check=True)
        self._set(self.home)

    def _set(self, fd: int) -> None:
        if self.libc.setns(fd, CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), "setns (network namespace)")

    def enter(self) -> None:
        self._set(self.ns)

    def leave(self) -> None:
        self._set(self.home)

    def close(self) -> None:
        os.close(self.ns)
        os.close(self.home)


@pytest.fixture(scope="session")
def loopback_netns():
    """The session's loopback-only network namespace (:class:`_Netns`), made on first use."""
    ns = _Netns()
    yield ns
    ns.close()


@pytest.fixture(scope="module")
def ray_cluster(loopback_netns):
    """One local Ray cluster (2 CPUs) for the module, inside the loopback-only network namespace.

    Yields ``(ray, address)``: the connected module and the cluster's address, which a
    command run from the test (same namespace) joins with ``--ray-address``.
    """
    import ray

    if ray.is_initialized():
        ray.shutdown()
    loopback_netns.enter()
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
        addr = ray.get_runtime_context().gcs_address
        assert addr.startswith("127.0.0.1:"), f"Ray is not on loopback: {addr}"
        yield ray, addr
    finally:
        ray.shutdown()
        loopback_netns.leave()


def live_suit(folder: Path) -> Path:
    """The example suit with its segments named by the DOTs' device ids, as a live source sends them
    (the bundled suit matches the sensors by export file name, which a live stream has not)."""
    text = (EX / "suit.toml").read_text()
    for pat, dev in (("1TRK_*", "80710194DFC4"), ("3RUA_*", "0A8BB2DFBE36"), ("4RLA_*", "7DC614D56042"),
                     ("5RHA_*", "1D7DA846B421")):
        text = text.replace(f'"{pat}"', f'"{dev}"')
    out = folder / "live_suit.toml"
    out.write_text(text)
    return out


def make_archive(folder: Path, takes: dict[str, Path], start_utc: str = "2026-03-02T10:59:50+00:00",
                 parts: int = 2) -> Path:
    """A Parquet shift archive of replayed takes, as the recorder leaves it after rotations.

    Each worker's take is replayed from ``start_utc`` (UTC wall clock of the first
    arrival: the default crosses 11:00, so a 25 s take lands in two hour partitions),
    split into ``parts`` parts in arrival order, each converted as the recorder converts
    a closed part (:func:`ergocap.io.live_archive.write_archive_part`).
    """
    import datetime as dt
    import json

    from ergocap.io.live_archive import write_archive_part
    from ergocap.io.live_recording import FORMAT_NAME, VERSION
    from ergocap.io.packets import recording_packets
    from ergocap.pipeline import Pipeline

    folder.mkdir(parents=True, exist_ok=True)
    wall0 = dt.datetime.fromisoformat(start_utc).timestamp()
    mono0 = 5000.0  # the recorder's monotonic clock at the first arrival
    (folder / "manifest.json").write_text(json.dumps({"format": FORMAT_NAME, "version": VERSION,
                                                      "started_unix_s": wall0, "started_monotonic_s": mono0}))
    p = Pipeline.from_files(EX / "suit.toml")
    packets = []
    for worker, take in takes.items():
        packets += list(recording_packets(p.read(take), worker, t0=mono0))
    packets.sort(key=lambda x: x.arrival_time_s)  # interleaved workers, as a live source delivers them
    n = len(packets)
    for k in range(parts):
        chunk = packets[k * n // parts:(k + 1) * n // parts]
        write_archive_part(folder, k, chunk, [("E", {"t": mono0, "wall": wall0, "event": "clock"})], wall0 - mono0)
    return folder
