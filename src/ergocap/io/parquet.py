"""Parquet files (pyarrow): a :class:`Recording` losslessly, and plain column tables.

Recording layout: columns ``time_s``, ``packet_counter`` (if any), then per sensor
``<id>_qw <id>_qx <id>_qy <id>_qz``, ``<id>_acc_x …``, ``<id>_gyr_x …`` (rad/s),
``<id>_mag_x …``; per-sample arrays of ``source`` (first axis N, e.g. the original
packet counters) as columns ``source.<key>.<i>``; everything else (ids, rate, the rest
of ``source``) as JSON under the schema metadata key ``ergocap``. Floats are stored as
float64 and NaN gaps stay NaN, so write -> read is exact.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from .files import parse_json_text
from .recording import InputError, Recording, check_quaternions, check_rate

__all__ = ["write_recording_parquet", "read_recording_parquet", "write_table_parquet", "read_table_parquet"]

FORMAT = "parquet"
_KEY = b"ergocap"
_VERSION = 1
_AXES = {"acc": ("x", "y", "z"), "gyr": ("x", "y", "z"), "mag": ("x", "y", "z")}


def _encode(v: Any, where: str) -> Any:
    """JSON-able form of a ``source`` value; arrays and tuples are tagged so they come back as such."""
    if isinstance(v, np.ndarray):
        return {"__ndarray__": _encode(v.tolist(), where), "dtype": v.dtype.str, "shape": list(v.shape)}
    if isinstance(v, tuple):
        return {"__tuple__": [_encode(x, where) for x in v]}
    if isinstance(v, list):
        return [_encode(x, where) for x in v]
    if isinstance(v, dict):
        if not all(isinstance(k, str) for k in v):
            raise InputError(f"{where}: dict keys must be str to be stored in Parquet metadata")
        return {k: _encode(x, f"{where}.{k}") for k, x in v.items()}
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    if v is None or isinstance(v, (str, bool, int, float)):
        return v
    raise InputError(f"{where}: cannot store a {type(v).__name__} in Parquet metadata; expected numbers, str, lists, dicts or arrays")


def _decode(v: Any) -> Any:
    if isinstance(v, dict):
        if "__ndarray__" in v:
            return np.array(v["__ndarray__"], dtype=np.dtype(v["dtype"])).reshape(v["shape"])
        if "__tuple__" in v:
            return tuple(_decode(x) for x in v["__tuple__"])
        return {k: _decode(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_decode(x) for x in v]
    return v


def _dumps(meta: dict[str, Any]) -> bytes:
    return json.dumps(meta, allow_nan=True).encode()


def write_recording_parquet(path: str | Path, recording: Recording) -> None:
    """Write a Recording to Parquet (lossless).

    Parameters
    ----------
    path : str or Path
    recording : Recording
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    r = recording
    n = r.n_samples
    cols: dict[str, np.ndarray] = {}

    def put(name: str, a: np.ndarray) -> None:
        if name in cols:
            raise InputError(f"two fields map to the Parquet column {name!r} (sensor ids {list(r.sensor_ids)})")
        cols[name] = a

    put("time_s", r.time_s)
    if r.packet_counter is not None:
        put("packet_counter", np.asarray(r.packet_counter, dtype=np.int64))
    for j, sid in enumerate(r.sensor_ids):
        for k, c in enumerate("wxyz"):
            put(f"{sid}_q{c}", r.quat[:, j, k])
        for name, axes in _AXES.items():
            a = getattr(r, name)
            if a is not None:
                for k, c in enumerate(axes):
                    put(f"{sid}_{name}_{c}", a[:, j, k])
    arrays: dict[str, dict[str, Any]] = {}
    rest: dict[str, Any] = {}
    for key, v in r.source.items():
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n and v.dtype.kind in "biuf":
            flat = v.reshape(n, -1)
            names = [f"source.{key}.{i}" for i in range(flat.shape[1])]
            for i, name in enumerate(names):
                put(name, flat[:, i])
            arrays[key] = {"shape": list(v.shape[1:]), "dtype": v.dtype.str, "columns": names}
        else:
            rest[key] = _encode(v, f"source[{key!r}]")
    meta = {
        "kind": "recording",
        "version": _VERSION,
        "sensor_ids": list(r.sensor_ids),
        "rate_hz": float(r.rate_hz),
        "channels": [m for m in _AXES if getattr(r, m) is not None],
        "source": rest,
        "source_arrays": arrays,
        "source_order": list(r.source),
    }
    table = pa.table(cols).replace_schema_metadata({_KEY: _dumps(meta)})
    pq.write_table(table, str(path))


def _read(path: str | Path, kind: str) -> tuple[Any, dict[str, Any]]:
    import pyarrow.parquet as pq

    where = str(path)
    if not Path(path).is_file():
        raise InputError(f"{where}: no such file")
    try:
        table = pq.read_table(str(path))
    except MemoryError:  # a damaged footer can declare more data than the file holds
        raise InputError(f"{where}: not a readable Parquet file (its metadata asks for more memory than there is)") from None
    except Exception as e:  # pyarrow raises ArrowInvalid/OSError/... on non-Parquet input
        raise InputError(f"{where}: not a readable Parquet file ({str(e)[:200]})") from None
    raw = (table.schema.metadata or {}).get(_KEY)
    if raw is None:
        if kind == "table":
            return table, {}
        raise InputError(f"{where}: no 'ergocap' schema metadata; expected a file written by write_recording_parquet")
    try:
        meta = parse_json_text(raw, f"{where}: 'ergocap' metadata")
    except UnicodeDecodeError:
        raise InputError(f"{where}: 'ergocap' metadata is not UTF-8 JSON") from None
    if not isinstance(meta, dict):
        raise InputError(f"{where}: 'ergocap' metadata is not a JSON object")
    if meta.get("kind") != kind:
        raise InputError(f"{where}: holds a {str(meta.get('kind'))[:40]!r}, expected a {kind!r}")
    return table, meta


def read_recording_parquet(path: str | Path) -> Recording:
    """Read a Recording written by :func:`write_recording_parquet`.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Recording
        Equal to the one written (arrays bit for bit, ``source`` values with their types).

    Raises
    ------
    InputError
        If the file is not Parquet, lacks the metadata, or a column is missing.
    """
    where = str(path)
    table, meta = _read(path, "recording")
    try:
        return _recording(where, table, meta)
    except InputError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError, MemoryError) as e:
        # Metadata of the wrong shape (edited by hand, or damaged with a valid footer).
        raise InputError(f"{where}: 'ergocap' metadata or columns do not describe a recording "
                         f"({type(e).__name__}: {str(e)[:120]})") from None


def _recording(where: str, table: Any, meta: dict[str, Any]) -> Recording:
    import pyarrow as pa

    names = set(table.column_names)

    def col(name: str) -> np.ndarray:
        if name not in names:
            raise InputError(f"{where}: column {name!r} missing; expected it from the metadata")
        c = table.column(name)
        if not (pa.types.is_floating(c.type) or pa.types.is_integer(c.type)):
            raise InputError(f"{where}: column {name!r} is {c.type}, expected numbers")
        return c.to_numpy()

    ids = meta["sensor_ids"]
    if not isinstance(ids, list) or not all(isinstance(x, str) for x in ids):
        raise InputError(f"{where}: metadata 'sensor_ids' must be a list of names")
    for k in ("channels", "source_order"):
        if not isinstance(meta.get(k, []), list):
            raise InputError(f"{where}: metadata {k!r} must be a list")
    if not isinstance(meta.get("source", {}), dict) or not isinstance(meta.get("source_arrays", {}), dict):
        raise InputError(f"{where}: metadata 'source' and 'source_arrays' must be objects")
    unknown = [m for m in meta["channels"] if m not in _AXES]
    if unknown:
        raise InputError(f"{where}: metadata 'channels' {unknown}: expected some of {list(_AXES)}")
    quat = np.stack([np.stack([col(f"{s}_q{c}") for c in "wxyz"], -1) for s in ids], 1) if ids else None
    chans = {
        m: np.stack([np.stack([col(f"{s}_{m}_{c}") for c in _AXES[m]], -1) for s in ids], 1)
        for m in meta["channels"]
    }
    t = col("time_s")
    if not np.all(np.isfinite(t)):
        raise InputError(f"{where}: column 'time_s' holds non-finite times")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:  # said here with the file's name (Recording would say it without)
        i = int(back[0]) + 1
        raise InputError(f"{where}: column 'time_s' must increase strictly; row {i + 1} ({t[i]!r} s) is not after "
                         f"row {i} ({t[i - 1]!r} s)")
    if quat is not None:
        quat = _unit(quat, where)
    source = {k: _decode(v) for k, v in meta["source"].items()}
    for key, spec in meta["source_arrays"].items():
        flat = np.stack([col(c) for c in spec["columns"]], -1).astype(np.dtype(spec["dtype"]))
        source[key] = flat.reshape([t.shape[0], *spec["shape"]])
    # Arrays and JSON values were split on write; restore the original key order.
    order = meta.get("source_order", list(source))
    return Recording(
        time_s=t,
        sensor_ids=tuple(ids),
        quat=quat if quat is not None else np.empty((t.shape[0], 0, 4)),
        rate_hz=check_rate(meta["rate_hz"], f"{where}: metadata 'rate_hz'"),
        acc=chans.get("acc"),
        gyr=chans.get("gyr"),
        mag=chans.get("mag"),
        packet_counter=col("packet_counter") if "packet_counter" in names else None,
        source={k: source[k] for k in order},
    )


def _unit(q: np.ndarray, where: str) -> np.ndarray:
    """Quaternions as stored when already unit to 1e-12 (write -> read stays exact), others
    renormalised or refused (:func:`~ergocap.io.recording.check_quaternions`)."""
    q = np.asarray(q, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        off = ~(np.abs(np.linalg.norm(q, axis=-1) - 1.0) <= 1e-12)
    if not off.any():
        return q
    out = q.copy()
    out[off] = check_quaternions(q[off], f"{where}: quaternion columns")
    return out


def write_table_parquet(path: str | Path, table: Mapping[str, ArrayLike], metadata: Mapping[str, Any] | None = None) -> None:
    """Write a plain table (e.g. joint angles) to Parquet.

    Parameters
    ----------
    path : str or Path
    table : mapping of str to array_like, shape (N,)
        Columns of equal length, written in mapping order with their dtypes.
    metadata : mapping, optional
        JSON-able metadata (units, provenance), returned by ``read_table_parquet(..., with_metadata=True)``.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {str(k): np.asarray(v) for k, v in table.items()}
    lengths = {k: v.shape for k, v in cols.items()}
    if any(v.ndim != 1 for v in cols.values()) or len({s for s in lengths.values()}) > 1:
        raise InputError(f"table columns must be 1-D and of equal length, got shapes {lengths}")
    meta = {"kind": "table", "version": _VERSION, "metadata": _encode(dict(metadata or {}), "metadata")}
    pq.write_table(pa.table(cols).replace_schema_metadata({_KEY: _dumps(meta)}), str(path))


def read_table_parquet(
    path: str | Path, with_metadata: bool = False
) -> dict[str, np.ndarray] | tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a plain Parquet table as a dict of column -> 1-D array.

    Parameters
    ----------
    path : str or Path
    with_metadata : bool
        Also return the metadata given to :func:`write_table_parquet`.

    Returns
    -------
    dict of str to numpy.ndarray, or (dict, dict) with ``with_metadata``
    """
    table, meta = _read(path, "table")
    try:
        out = {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
        return (out, _decode(meta.get("metadata", {}))) if with_metadata else out
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError, MemoryError) as e:
        raise InputError(f"{path}: not a readable table ({type(e).__name__}: {str(e)[:120]})") from None
    except Exception as e:  # pyarrow's own errors while converting a damaged column
        raise InputError(f"{path}: not a readable table ({str(e)[:120]})") from None
