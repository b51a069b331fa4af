"""Crash-safe streaming Parquet writer for one run.

Rows are buffered in preallocated column arrays and written as whole Parquet part files of
``chunk_rows`` rows. Each file is written under a hidden temporary name, fsynced and atomically
renamed, so a killed run leaves only complete files that every reader can open. A JSON manifest
marks the run ``running``, ``complete`` or ``failed``.

A run is written *aside*, under ``OUT/.relaysim/staging/``, while it holds the partition's lock
(``OUT/.relaysim/locks/``; a second writer of the same partition is refused with one line). It
is swapped into place only when it ends: the old manifest moves out first and the new one in
last, so a ``complete`` manifest always describes exactly the files beside it, and until a new
run completes the old one stays where it was. A failed run replaces nothing complete: it is
swapped in only where no complete run was (so what it recorded is readable where a reader
looks), else kept under ``OUT/.relaysim/failed/``. Layout (Hive partitions)::

    OUT/trace/scenario=S/strategy=X/seed=N/part-00000.parquet   one row per recorded period
    OUT/links/scenario=S/strategy=X/seed=N/part-00000.parquet   one row per recorded period+link
    OUT/summary/scenario=S/strategy=X/seed=N/part-00000.parquet one row per run
    OUT/link_summary/...                                       one row per run and link
    OUT/runs/scenario=S/strategy=X/seed=N/manifest.json, scenario.json

Every Parquet file carries ``relaysim`` key-value metadata: schema version, package version,
strategy name / distribution / version, seed, scenario hash and the resolved scenario.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from filelock import FileLock, Timeout

from relaysim.columns import LINK_COLUMNS, TRACE_BASE
from relaysim.errors import ResultsError
from relaysim.identity import check_folder
from relaysim.layout import INT_COLUMNS, TraceBase

SCHEMA_VERSION = 1
TABLES = ("trace", "links", "summary", "link_summary")
#: The hidden folder of a results folder: locks, runs being written, failed attempts kept aside.
HIDDEN = ".relaysim"


def partition_value(strategy: str) -> str:
    """How a strategy name appears in partition paths and read-back tables: a ``module:Class``
    strategy becomes ``module.Class``."""
    return re.sub(r"[^A-Za-z0-9_.-]", ".", strategy)


def partition(scenario: str, strategy: str, seed: int) -> str:
    """The Hive partition path of a run (see :func:`partition_value`)."""
    return f"scenario={scenario}/strategy={partition_value(strategy)}/seed={seed}"


class PartitionBusy(ResultsError):
    """Another writer (a live process) holds the partition's lock: a run of it is being written."""


def lock_path(out: Path, part: str) -> Path:
    """The lock file of partition ``part`` of results folder ``out``."""
    return out / HIDDEN / "locks" / f"{hashlib.sha256(part.encode()).hexdigest()[:16]}.lock"


def partition_busy(out: Path, part: str) -> bool:
    """Whether a run of partition ``part`` is being written now: its lock is held (by another
    process, or another writer in this one). A process that ended holds no lock, however it
    ended. Told by taking the lock for an instant, so it creates nothing."""
    path = lock_path(out, part)
    try:
        if not path.is_file():
            return False
        probe = FileLock(path)
        probe.acquire(timeout=0)
    except Timeout:
        return True
    except OSError:  # an unreadable folder: the run itself will say so
        return False
    probe.release()
    return False


def write_atomic(path: Path, write) -> None:
    """Write ``path`` through ``write(fileobj)`` to a hidden temp name, fsync, then rename.
    On any failure (a full disk) the temporary file is removed and the error re-raised."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class _Columns:
    """A fixed-capacity buffer of typed columns that flushes to numbered Parquet parts."""

    def __init__(self, folder: Path, dtypes: dict[str, Any], capacity: int, metadata: dict) -> None:
        self.folder = folder
        self.capacity = capacity
        self.cols = {k: np.empty(capacity, dtype=dt) for k, dt in dtypes.items()}
        self.n = 0
        self.parts = 0
        self.metadata = metadata

    def append(self, columns: dict[str, np.ndarray]) -> None:
        """Append equal-length column slices, flushing whole parts as the buffer fills."""
        total = len(next(iter(columns.values())))
        done = 0
        while done < total:
            take = min(total - done, self.capacity - self.n)
            for key, values in columns.items():
                self.cols[key][self.n : self.n + take] = values[done : done + take]
            self.n += take
            done += take
            if self.n == self.capacity:
                self.flush()

    def add_column(self, name: str, fill: float) -> None:
        self.cols[name] = np.full(self.capacity, fill)

    def flush(self) -> None:
        if self.n == 0:
            return
        table = pa.table({k: v[: self.n] for k, v in self.cols.items()})
        table = table.replace_schema_metadata(self.metadata)
        path = self.folder / f"part-{self.parts:05d}.parquet"
        write_atomic(path, lambda f: pq.write_table(table, f, compression="zstd"))
        self.parts += 1
        self.n = 0


class Recorder:
    """Streams one run's trace and links to Parquet and writes its summary and manifest."""

    def __init__(
        self,
        out_dir: str | Path,
        *,
        scenario_name: str,
        strategy: str,
        seed: int,
        node_ids: tuple[str, ...],
        provenance: dict[str, Any],
        resolved_scenario: dict,
        chunk_rows: int = 65_536,
        links: bool = True,
        relays: tuple[str, ...] | None = None,
        trace_columns: tuple[str, ...] = TRACE_BASE,
    ) -> None:
        if not str(out_dir).strip():
            raise ResultsError("the results folder is empty (--out ''); give a folder, e.g. --out results")
        self.out = Path(out_dir)
        self.scenario_name = scenario_name
        self.strategy = strategy
        self.part = partition(scenario_name, strategy, seed)
        self.node_ids = node_ids
        self.links_enabled = links
        #: Several relays: their ids, and each trace and links row says whose it is (``relay``).
        self.relays = relays
        self.trace_columns = trace_columns  # the columns before the info values
        self.chunk_rows = chunk_rows
        self.provenance = provenance
        self.resolved_scenario = resolved_scenario
        self.metadata = {
            b"relaysim": json.dumps(
                {"schema_version": SCHEMA_VERSION, **provenance, "scenario": resolved_scenario},
                sort_keys=True,
            ).encode()
        }
        self.trace: _Columns | None = None
        self.links: _Columns | None = None
        self.info_keys: tuple[str, ...] = ()
        self.started = time.time()
        self.stage: Path | None = None
        self._lock: FileLock | None = None

    # Lifecycle ------------------------------------------------------------------------------

    def open(self) -> None:
        """Take the partition's lock and create the run's folders aside (see the module
        docstring); the partition itself is not touched until the run ends."""
        with self._io("cannot write results to"):
            if self.out.is_symlink() and not self.out.exists():
                raise ResultsError(
                    f"{self.out} is a symbolic link to {os.readlink(self.out)}, which does not exist; "
                    "create that folder or give another --out"
                )
            self.out.mkdir(parents=True, exist_ok=True)
            probe = self.out / f".relaysim-write-test-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
            path = lock_path(self.out, self.part)
            key, locks = path.stem, path.parent
            locks.mkdir(parents=True, exist_ok=True)
            self._lock = FileLock(path)
            try:
                self._lock.acquire(timeout=0)
            except Timeout:
                raise PartitionBusy(
                    f"{self.out / 'runs' / self.part} is being written by another relaysim run; "
                    "wait for it to finish, or write to another --out"
                ) from None
        try:
            self._stage(key, locks)
        except BaseException:
            self._release()
            raise

    def _stage(self, key: str, locks: Path) -> None:
        """Check that the folder holds no other configuration under this scenario name and
        create the run's staging folder, both under the scenario's lock (so two runs of
        different configurations started at once cannot both pass)."""
        scenario_key = hashlib.sha256(self.scenario_name.encode()).hexdigest()[:16]
        lock = FileLock(locks / f"scenario-{scenario_key}.lock", timeout=60)
        with lock, self._io("cannot write results to"):
            check_folder(self.out, self.part, self.resolved_scenario, self.scenario_name, self.strategy)
            self._make_stage(key)

    def _make_stage(self, key: str) -> None:
        with self._io("cannot write results to"):
            staging = self.out / HIDDEN / "staging"
            staging.mkdir(exist_ok=True)
            for stale in staging.glob(f"{key}-*"):  # left by a killed run of this partition
                shutil.rmtree(stale, ignore_errors=True)
            self.stage = staging / f"{key}-{uuid.uuid4().hex[:12]}"
            for table in (*TABLES, "runs"):
                (self.stage / table).mkdir(parents=True)
            write_atomic(
                self.stage / "runs" / "scenario.json",
                lambda f: f.write(json.dumps(self.resolved_scenario, indent=2).encode()),
            )
            self._manifest("running")

    @contextlib.contextmanager
    def _io(self, what: str):
        """Turn an OSError (a full disk, a removed folder) into one-line ResultsError."""
        try:
            yield
        except ResultsError:
            raise
        except OSError as exc:
            raise ResultsError(f"{what} {self.out}: {exc.strerror or exc}") from None

    def _folder(self, table: str) -> Path:
        assert self.stage is not None, "open() first"
        return self.stage / table

    def start_columns(self, info_keys: tuple[str, ...]) -> None:
        """Fix the trace schema. Called with the strategy's info keys at its first decision; if
        periods were recorded before it (CSI latency), their info columns are NaN."""
        if self.trace is not None:
            self._add_info_columns(info_keys)
            return
        self.info_keys = info_keys
        trace: dict[str, Any] = {name: np.float64 for name in self.trace_columns}
        trace.update({name: np.int64 for name in INT_COLUMNS})
        trace.update({f"info_{k}": np.float64 for k in info_keys})
        if self.relays is not None:
            trace["relay"] = object
        self.trace = _Columns(self._folder("trace"), trace, self.chunk_rows, self.metadata)
        if self.links_enabled:
            links: dict[str, Any] = {"tick": np.int64, "time_s": np.float64, "link": np.int16}
            if self.relays is not None:
                links["relay"] = object
            links.update({name: np.float64 for name in LINK_COLUMNS})
            cap = self.chunk_rows * len(self.node_ids)
            self.links = _Columns(self._folder("links"), links, cap, self.metadata)

    def _add_info_columns(self, info_keys: tuple[str, ...]) -> None:
        assert self.trace is not None
        new = [k for k in info_keys if k not in self.info_keys]
        if not new:
            return
        if self.trace.parts:
            # Whole parts without these columns are on disk already; a dataset must keep one
            # schema, so the columns are left out rather than written inconsistently.
            return
        for k in new:
            self.trace.add_column(f"info_{k}", np.nan)
        self.info_keys = (*self.info_keys, *new)

    def append(
        self, trace_rows: np.ndarray, link_rows: np.ndarray, info_keys: tuple[str, ...], relay: int = 0
    ) -> None:
        """Append recorded periods: ``trace_rows`` (m x (trace_columns + info_keys)) and
        ``link_rows`` (m x links x LINK_COLUMNS), as written by ``record_row``; of the
        ``relay``-th relay when there are several."""
        with self._io("cannot write results to"):
            self._append(trace_rows, link_rows, info_keys, relay)

    def _append(
        self, trace_rows: np.ndarray, link_rows: np.ndarray, info_keys: tuple[str, ...], relay: int = 0
    ) -> None:
        if self.trace is None:
            self.start_columns(info_keys)
        assert self.trace is not None
        m = len(trace_rows)
        columns = {name: trace_rows[:, c] for c, name in enumerate(self.trace_columns)}
        for name in INT_COLUMNS:
            columns[name] = trace_rows[:, TraceBase[name]].astype(np.int64)
        nan = np.full(m, np.nan)
        for k in self.info_keys:
            c = len(self.trace_columns) + info_keys.index(k) if k in info_keys else None
            columns[f"info_{k}"] = trace_rows[:, c] if c is not None else nan
        if self.relays is not None:
            columns["relay"] = np.full(m, self.relays[relay], dtype=object)
        self.trace.append(columns)
        if self.links is not None:
            n = len(self.node_ids)
            links = {name: link_rows[:, :, c].reshape(-1) for c, name in enumerate(LINK_COLUMNS)}
            links["tick"] = np.repeat(columns["tick"], n)
            links["time_s"] = np.repeat(trace_rows[:, TraceBase.time_s], n)
            links["link"] = np.tile(np.arange(n, dtype=np.int16), m)
            if self.relays is not None:
                links["relay"] = np.full(m * n, self.relays[relay], dtype=object)
            self.links.append(links)

    def _flush(self) -> None:
        for cols in (self.trace, self.links):
            if cols is not None:
                cols.flush()

    def close(self, summary: dict[str, Any], link_summary: dict[str, np.ndarray]) -> None:
        """Flush the last chunks, write the summary tables, mark the run complete and swap it
        into place."""
        try:
            with self._io("cannot write results to"):
                self._flush()
                self._write_table("summary", {k: [v] for k, v in summary.items()})
                self._write_table("link_summary", self._link_summary(link_summary))
                self._manifest("complete", summary=summary, files=self._files())
                self._swap_in()
        except BaseException as exc:
            self.fail(exc)
            raise
        self._release()

    def fail(self, error: BaseException) -> None:
        """Keep what was recorded so far readable, mark the run failed, and put it in place
        unless a complete run is there (then keep it under ``.relaysim/failed/``)."""
        if self.stage is None or not self.stage.exists():
            self._release()
            return
        with contextlib.suppress(Exception):
            self._flush()
        try:
            self._manifest("failed", error=failure(error), files=self._files())
        except Exception:  # noqa: BLE001 - a full disk: no manifest rather than a stale "running" one
            with contextlib.suppress(OSError):
                (self._folder("runs") / "manifest.json").unlink()
        with contextlib.suppress(Exception):
            if run_status_at(self.out, self.part) == "complete":
                kept = self.out / HIDDEN / "failed" / self.part
                kept.parent.mkdir(parents=True, exist_ok=True)
                shutil.rmtree(kept, ignore_errors=True)
                os.replace(self._folder("runs").parent, kept)
            else:
                self._swap_in()
        self._release()

    def _files(self) -> dict[str, list[str]]:
        """The part files of each table of this run, as the manifest lists them."""
        return {t: sorted(p.name for p in self._folder(t).glob("part-*.parquet")) for t in TABLES}

    def _swap_in(self) -> None:
        """Move the run from its staging folder into the partition (see the module docstring).
        Interrupted (Ctrl-C, an OSError), it undoes the renames it made, so the partition holds
        the old run again and the new one is back in its staging folder."""
        stage = self._folder("runs").parent
        old = stage / "replaced"
        old.mkdir(exist_ok=True)
        done: list[tuple[Path, Path]] = []

        def move(src: Path, dst: Path) -> None:
            os.replace(src, dst)
            done.append((src, dst))

        runs = self.out / "runs" / self.part
        try:
            if runs.exists():
                move(runs, old / "runs")  # first: no manifest claims what is being replaced
            for table in TABLES:
                target = self.out / table / self.part
                if target.exists():
                    move(target, old / table)
                target.parent.mkdir(parents=True, exist_ok=True)
                move(stage / table, target)
            runs.parent.mkdir(parents=True, exist_ok=True)
            move(stage / "runs", runs)  # last: the new manifest with its files in place
        except BaseException:
            for src, dst in reversed(done):
                with contextlib.suppress(OSError):
                    os.replace(dst, src)
            raise
        shutil.rmtree(stage, ignore_errors=True)

    def _release(self) -> None:
        if self._lock is not None:
            with contextlib.suppress(Exception):
                self._lock.release()
            self._lock = None

    def _link_summary(self, link_summary: dict[str, np.ndarray]) -> dict[str, Any]:
        """The link_summary table's columns: a row per link (per relay and link with several
        relays, whose ``link_summary`` values are then (relays, links) arrays)."""
        n = len(self.node_ids)
        if self.relays is None:
            return {"link": np.arange(n, dtype=np.int16), "node": list(self.node_ids), **link_summary}
        k = len(self.relays)
        return {
            "relay": [r for r in self.relays for _ in range(n)],
            "link": np.tile(np.arange(n, dtype=np.int16), k),
            "node": list(self.node_ids) * k,
            **{key: np.asarray(v).reshape(-1) for key, v in link_summary.items()},
        }

    def _write_table(self, name: str, columns: dict) -> None:
        table = pa.table(columns).replace_schema_metadata(self.metadata)
        path = self._folder(name) / "part-00000.parquet"
        write_atomic(path, lambda f: pq.write_table(table, f))

    def _manifest(self, status: str, **extra: Any) -> None:
        doc = {
            "status": status,
            "partition": self.part,
            "schema_version": SCHEMA_VERSION,
            "started_unix": self.started,
            "updated_unix": time.time(),
            "parts": {
                name: cols.parts
                for name, cols in (("trace", self.trace), ("links", self.links))
                if cols is not None
            },
            **self.provenance,
            **extra,
        }
        path = self._folder("runs") / "manifest.json"
        write_atomic(path, lambda f: f.write(json.dumps(doc, indent=2, default=str).encode()))


def failure(error: BaseException) -> str:
    """What a failed run's manifest says of its error: never empty (Ctrl-C's message is)."""
    text = str(error).strip()
    if isinstance(error, KeyboardInterrupt):
        return f"interrupted (KeyboardInterrupt){': ' + text if text else ''}"
    return text or type(error).__name__


def run_status_at(out: Path, part: str) -> str:
    """``complete`` if ``out`` holds a complete manifest for partition ``part`` whose listed
    files are exactly the part files beside it; else ``running``, ``failed``, ``partial``
    (files and manifest disagree) or ``missing``."""
    try:
        doc = json.loads((out / "runs" / part / "manifest.json").read_text())
    except (OSError, ValueError):
        return "missing"
    if not isinstance(doc, dict):
        return "missing"
    status = doc.get("status")
    if status != "complete":
        return str(status) if status in ("running", "failed") else "missing"
    files = doc.get("files")
    if not isinstance(files, dict):
        return "partial"
    for table in TABLES:
        present = sorted(p.name for p in (out / table / part).glob("part-*.parquet"))
        if present != sorted(files.get(table) or []):
            return "partial"
    return "complete"
