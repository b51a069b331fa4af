"""Reading a results folder back: ``load_results(path)`` -> tidy pandas DataFrames.

The folder is a plain Hive-partitioned Parquet dataset (see :mod:`relaysim.recorder`); this
module only saves typing. pandas (``pd.read_parquet("results/trace")``), pyarrow and DuckDB
(``read_parquet('results/trace/**/*.parquet', hive_partitioning = true)``) read it directly.

A results folder is shared and long-lived, so reading it does not trust it: whatever cannot be
read (a file that is not Parquet or not relaysim's, one whose columns conflict with the others, a
folder that is not ``scenario=S/strategy=X/seed=N``, a corrupt run manifest) is skipped with a
:class:`ResultsWarning` that names it, and the rest is read.

A trace can be far larger than memory as a DataFrame (a few hundred bytes a row): ``load_results``
reads only the ``tables`` asked for, :func:`read_table` only the ``columns`` and rows (``filter``)
asked for, and :class:`TableRuns` reads a table one run at a time (docs/results.md, "Big traces").
"""

from __future__ import annotations

import ast
import contextlib
import json
import re
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from relaysim.errors import ResultsError
from relaysim.recorder import TABLES, run_status_at

PARTITIONS = ["scenario", "strategy", "seed"]
#: The partition columns' types, fixed rather than inferred so that a stray ``seed=abc`` folder
#: cannot turn every seed into a string.
PARTITION_SCHEMA = pa.schema([("scenario", pa.string()), ("strategy", pa.string()), ("seed", pa.int64())])
_HIVE = ds.partitioning(PARTITION_SCHEMA, flavor="hive")
#: What relaysim writes as scenario and strategy partition values (see ``partition_value``).
_NAME = re.compile(r"[A-Za-z0-9_.-]+")
_INT64 = (-(2**63), 2**63 - 1)
STATUSES = ("running", "complete", "failed")
#: A manifest is a few kB; reading a huge file into memory just to reject it is not worth it.
MAX_MANIFEST_BYTES = 16 * 2**20


class ResultsWarning(UserWarning):
    """Part of a results folder could not be read and was skipped, or is not a complete run."""


def _warn(message: str) -> None:
    # Point the warning at the code that asked relaysim to read, not at relaysim's insides.
    level, frame = 2, sys._getframe(1)
    while frame is not None and frame.f_globals.get("__name__", "").split(".")[0] == "relaysim":
        level, frame = level + 1, frame.f_back  # type: ignore[assignment]
    warnings.warn(message, ResultsWarning, stacklevel=level)


def _first_line(exc: BaseException) -> str:
    """pyarrow's messages run to many lines (whole schemas); the first one says what is wrong."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _short(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class Results:
    """The tables of a results folder. ``links`` carries the node name of each link."""

    trace: pd.DataFrame
    links: pd.DataFrame
    summary: pd.DataFrame
    link_summary: pd.DataFrame
    runs: pd.DataFrame  # one row per run manifest: status, error, provenance


# Finding what can be read ------------------------------------------------------------------------


def _hidden(path: Path) -> bool:
    # pyarrow's own convention: '.tmp' files, '_SUCCESS' markers and such are not data.
    return path.name.startswith((".", "_"))


def _partition_problem(key: str, value: str) -> str | None:
    if key == "seed":
        if not value.isascii() or not value.isdigit():
            return f"seed '{_short(value, 30)}' is not a whole number"
        if int(value) > _INT64[1]:
            return f"seed {_short(value, 30)} does not fit in 64 bits"
        return None
    if not _NAME.fullmatch(value):
        return f"'{_short(value, 30)}' is not a {key} name (letters, digits, '_', '.', '-')"
    return None


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:  # a folder that can be listed but not searched: its entries cannot be read
        return False


def _entries(folder: Path) -> list[Path]:
    try:
        return sorted(p for p in folder.iterdir() if not _hidden(p))
    except OSError as exc:
        _warn(f"skipped {folder}: cannot list it ({exc.strerror or exc})")
        return []


def _partition_dirs(folder: Path, depth: int = 0) -> Iterator[Path]:
    """The ``scenario=S/strategy=X/seed=N`` folders below ``folder``; every other entry on the
    way is skipped with a warning. Bounded depth: a symlink loop cannot make it recurse."""
    expected = PARTITIONS[depth]
    for entry in _entries(folder):
        key, sep, value = entry.name.partition("=")
        if not _is_dir(entry):
            problem: str | None = f"a file where a {expected}=... folder belongs"
        elif key != expected or not sep:
            problem = f"not a {expected}=... folder (results are scenario=S/strategy=X/seed=N)"
        else:
            problem = _partition_problem(key, value)
        if problem:
            _warn(f"skipped {entry}: {problem}")
        elif depth == len(PARTITIONS) - 1:
            yield entry
        else:
            yield from _partition_dirs(entry, depth + 1)


def _parquet_files(folder: Path) -> list[Path]:
    files = []
    for leaf in _partition_dirs(folder):
        for entry in _entries(leaf):
            if _is_dir(entry) or entry.suffix != ".parquet":
                _warn(f"skipped {entry}: not a Parquet file (part-N.parquet)")
            else:
                files.append(entry)
    return files


def _conflict(schema: pa.Schema, file_schema: pa.Schema) -> str:
    for field in file_schema:
        i = schema.get_field_index(field.name)
        if i >= 0 and not pa.types.is_null(field.type) and schema.field(i).type != field.type:
            return (
                f"its column '{field.name}' is {field.type} where the other files have {schema.field(i).type}"
            )
    return "its columns do not match the other files'"


def open_table(path: str | Path, table: str) -> ds.Dataset:
    """The readable Parquet files of one table as a pyarrow dataset, with the union of their
    columns (strategies record different ``info_*`` columns) and the partition columns.

    Files that cannot be read, that lie outside ``scenario=S/strategy=X/seed=N`` folders, or
    whose columns conflict with the others' types are skipped with a :class:`ResultsWarning`.
    """
    folder = Path(path) / table
    schemas = {}
    for f in _parquet_files(folder) if _is_dir(folder) else []:
        try:
            schemas[f] = pq.read_schema(f)
        except (OSError, pa.ArrowException) as exc:
            _warn(f"skipped {f}: not a readable Parquet file ({_first_line(exc)})")
    # relaysim's own files first, so that a foreign file cannot decide the columns' types.
    ordered = sorted(schemas, key=lambda f: b"relaysim" not in (schemas[f].metadata or {}))
    schema, kept = pa.schema([]), []
    for f in ordered:
        file_schema = schemas[f].remove_metadata()
        own = [name for name in PARTITIONS if name in file_schema.names]
        if own:
            _warn(f"skipped {f}: it has its own '{own[0]}' column (its {own[0]}= folder gives it)")
            continue
        try:
            schema = pa.unify_schemas([schema, file_schema])
        except (pa.ArrowException, TypeError, ValueError):
            _warn(f"skipped {f}: {_conflict(schema, file_schema)}")
            continue
        kept.append(f)
    schema = pa.unify_schemas([schema, PARTITION_SCHEMA])
    return ds.dataset(
        [str(f) for f in sorted(kept)],
        schema=schema,
        format="parquet",
        partitioning=_HIVE,
        partition_base_dir=str(folder),
    )


def _to_pandas(dataset: ds.Dataset, where: Path, filter=None, columns=None) -> pd.DataFrame:
    try:
        return dataset.to_table(filter=filter, columns=columns).to_pandas()
    except (OSError, ValueError, TypeError, pa.ArrowException) as exc:
        raise ResultsError(f"{where}: cannot read: {_first_line(exc)}") from None


def columns_hint(wanted: str, names) -> str:
    """What to say after "no column X": the nearest names, then the first columns and how many
    there are (a summary has dozens: the whole list would bury the message)."""
    import difflib

    names = [str(n) for n in names]
    near = difflib.get_close_matches(wanted, names, n=2)
    guess = f" (did you mean {' or '.join(repr(n) for n in near)}?)" if near else ""
    shown = ", ".join(names[:12])
    more = f", ... ({len(names)} in all)" if len(names) > 12 else ""
    return f"{guess}; columns: {shown}{more}"


def read_table(path: str | Path, table: str, filter=None, columns: list[str] | None = None) -> pd.DataFrame:
    """One table of a results folder as a DataFrame (empty if the folder has none of it).

    ``filter`` is a pyarrow dataset expression, pushed down to the partitions, e.g.
    ``pyarrow.dataset.field("strategy") == "capf"``. What cannot be read is skipped with a
    :class:`ResultsWarning` (see :func:`open_table`).
    """
    folder = Path(path) / table
    if not folder.is_dir():
        return pd.DataFrame()
    return _to_pandas(open_table(path, table), folder, filter, columns)


#: What :func:`load_results` can read: the four Parquet tables and the run manifests.
LOADABLE = (*TABLES, "runs")


def results_folder(path: str | Path) -> Path:
    """``path`` if it is a results folder (it has one of the tables), else one line saying not."""
    root = Path(path)
    if not root.is_dir() or not any((root / t).is_dir() for t in TABLES):
        raise ResultsError(f"{root}: not a relaysim results folder (no {', '.join(TABLES)} tables)")
    return root


def _loadable(tables) -> tuple[str, ...]:
    chosen = (tables,) if isinstance(tables, str) else tuple(tables)
    for t in chosen:
        if t not in LOADABLE:
            raise ResultsError(f"unknown table {_short(repr(t), 40)}; tables: {', '.join(LOADABLE)}")
    if not chosen:
        raise ResultsError(f"no table asked for; tables: {', '.join(LOADABLE)}")
    return chosen


def load_results(path: str | Path = "results", filter=None, tables=LOADABLE) -> Results:
    """The tables of the results folder at ``path`` (``tables``, default all of ``LOADABLE``;
    the others are empty DataFrames), rows restricted by ``filter`` (a pyarrow expression, see
    :func:`read_table`). A trace holds a row per recorded period: for a big one, ask for
    ``tables=("summary", "runs")`` and read the trace with :func:`read_table` (``columns``,
    ``filter``) or :class:`TableRuns` (docs/results.md, "Big traces"). Raises
    :class:`ResultsError` if ``path`` has no tables; skips what cannot be read with a
    :class:`ResultsWarning`."""
    root = results_folder(path)
    chosen = _loadable(tables)
    if "summary" in chosen:
        summary = read_table(root, "summary", filter)
    elif (root / "summary").is_dir():  # only what says whether a scenario mixes configurations
        table = open_table(root, "summary")
        held = [c for c in ("scenario", "model_hash") if c in table.schema.names]
        summary = _to_pandas(table, root / "summary", columns=held)
    else:
        summary = pd.DataFrame()
    loaded = {t: read_table(root, t, filter) if t in chosen else pd.DataFrame() for t in TABLES[:2]}
    loaded["summary"] = summary if "summary" in chosen else pd.DataFrame()
    names = read_table(root, "link_summary", filter) if {"links", "link_summary"} & set(chosen) else None
    loaded["link_summary"] = names if "link_summary" in chosen else pd.DataFrame()
    for scenario, found in mixed_configurations(summary).items():
        _warn(
            f"{root}: scenario '{scenario}' holds runs of {len(found)} configurations (model_hash "
            f"{', '.join(found[:3])}): group by model_hash, not by scenario alone"
        )
    links = loaded["links"]
    if not links.empty and names is not None and not names.empty:
        keys = [*PARTITIONS, "link"]
        if "relay" in links.columns and "relay" in names.columns:  # several relays: a row per relay and link
            keys.append("relay")
        loaded["links"] = links.merge(names[[*keys, "node"]], on=keys, how="left")
    runs = read_manifests(root) if "runs" in chosen else pd.DataFrame(columns=_RUN_COLUMNS)
    return Results(**loaded, runs=runs)


class TableRuns:
    """One table of a results folder, read a run at a time (never whole): the runs it holds
    and, for one run, only the columns asked for, whole (:meth:`read`) or a record batch at a
    time (:meth:`batches`). What a trace too big for memory needs.

    ``condition`` (a pyarrow expression, e.g. ``field("scenario") == "s"``) narrows the runs
    (on the partition columns) and the rows read. Unreadable files are skipped with a
    :class:`ResultsWarning` when the table is opened (see :func:`open_table`)."""

    def __init__(self, path: str | Path, table: str, condition=None, *, _dataset=None) -> None:
        self.folder = Path(path) / table
        self.dataset = open_table(path, table) if _dataset is None else _dataset
        self.condition = condition
        self._index: dict[tuple[str, str, int], list[ds.Fragment]] | None = None
        self._ordered: dict[tuple[str, str, int], bool] = {}

    def narrowed(self, condition) -> TableRuns:
        """The same table, its runs and rows narrowed further by ``condition``."""
        both = condition if self.condition is None else self.condition & condition
        return TableRuns(self.folder.parent, self.folder.name, both, _dataset=self.dataset)

    @property
    def columns(self) -> list[str]:
        return list(self.dataset.schema.names)

    def _fragments(self) -> dict[tuple[str, str, int], list[ds.Fragment]]:
        if self._index is None:
            index: dict[tuple[str, str, int], list[ds.Fragment]] = {}
            with self._reading():
                fragments = list(self.dataset.get_fragments(self.condition))
            for f in fragments:
                k = ds.get_partition_keys(f.partition_expression)
                index.setdefault((k["scenario"], k["strategy"], int(k["seed"])), []).append(f)
            self._index = index
        return self._index

    @contextlib.contextmanager
    def _reading(self):
        try:
            yield
        except (OSError, ValueError, TypeError, pa.ArrowException) as exc:
            raise ResultsError(f"{self.folder}: cannot read: {_first_line(exc)}") from None

    def runs(self) -> list[tuple[str, str, int]]:
        """The (scenario, strategy, seed) of every run with a file in the table, sorted."""
        return sorted(self._fragments())

    def _one(self, run: tuple[str, str, int]) -> ds.Dataset:
        fragments = self._fragments().get(tuple(run), [])
        return ds.FileSystemDataset(
            fragments, self.dataset.schema, ds.ParquetFileFormat(), pafs.LocalFileSystem()
        )

    def _check(self, columns: list[str]) -> list[str]:
        missing = [c for c in columns if c not in self.columns]
        if missing:
            raise ResultsError(f"{self.folder}: no column '{missing[0]}' in {self.folder.name}")
        return list(columns)

    def _scan(self, run: tuple[str, str, int], columns: list[str]) -> Iterator[pa.RecordBatch]:
        # File by file in file order (a run's files sort as recorded), on this thread: a batch
        # in memory, not a scanner's readahead of dozens.
        with self._reading():
            for f in self._fragments().get(tuple(run), []):
                yield from f.to_batches(
                    schema=self.dataset.schema,
                    columns=columns,
                    filter=self.condition,
                    use_threads=False,
                )

    def count(self, run: tuple[str, str, int]) -> int:
        """How many rows of the run meet ``condition``."""
        with self._reading():
            return self._one(run).count_rows(filter=self.condition)

    def read(self, run: tuple[str, str, int], columns: list[str]) -> pd.DataFrame:
        """The ``columns`` of one run's rows (those meeting ``condition``), in ``tick`` order
        where ``tick`` is among them (as recorded; sorted only if the files disagree)."""
        columns = self._check(columns)
        with self._reading():
            schema = pa.schema([self.dataset.schema.field(c) for c in columns])
            df = pa.Table.from_batches(self._scan(run, columns), schema)
            df = df.to_pandas()
        if "tick" in df.columns and not df.tick.is_monotonic_increasing:
            df = df.sort_values("tick", kind="stable").reset_index(drop=True)
        return df

    def in_order(self, run: tuple[str, str, int]) -> bool:
        """Whether the run's rows are stored in ``tick`` order (as relaysim writes them; a file
        added by hand may break it). Reads the ``tick`` column a batch at a time, once."""
        if run not in self._ordered:
            last, ordered = None, True
            for b in self._scan(run, ["tick"]) if "tick" in self.columns else ():
                ticks = b.column(0).to_numpy(zero_copy_only=False)
                if len(ticks) and (
                    (last is not None and ticks[0] < last) or bool((np.diff(ticks) < 0).any())
                ):
                    ordered = False
                    break
                last = ticks[-1] if len(ticks) else last
            self._ordered[run] = ordered
        return self._ordered[run]

    def batches(self, run: tuple[str, str, int], columns: list[str]) -> Iterator[pd.DataFrame]:
        """The ``columns`` of one run's rows, in ``tick`` order, a record batch at a time: the
        memory of a batch, whatever the length of the run (a run whose files are out of tick
        order is read whole and sorted, as :meth:`read`)."""
        columns = self._check(columns)
        if not self.in_order(run):
            yield self.read(run, columns)
            return
        for b in self._scan(run, columns):
            if b.num_rows:
                yield b.to_pandas()


def mixed_configurations(summary: pd.DataFrame) -> dict[str, list[str]]:
    """The scenario names whose runs are of several configurations (``model_hash``), with
    those hashes: possible only in a folder written before relaysim refused it, or merged by
    hand (relaysim.identity)."""
    if summary.empty or "model_hash" not in summary.columns:
        return {}
    out = {}
    for scenario, hashes in summary.groupby("scenario")["model_hash"]:
        found = sorted(h for h in hashes.dropna().unique() if h)
        if len(found) > 1:
            out[str(scenario)] = found
    return out


def one_configuration(summary: pd.DataFrame, where: str) -> None:
    """Refuse (one line) to tabulate a scenario name whose runs are of several configurations."""
    for scenario, found in mixed_configurations(summary).items():
        raise ResultsError(
            f"{where}: scenario '{scenario}' holds runs of {len(found)} configurations "
            f"(model_hash {', '.join(found[:3])}); relaysim does not average across them: "
            "move the runs of one configuration to another folder"
        )


_RUN_COLUMNS = [
    *PARTITIONS,
    "status",
    "error",
    "scenario_hash",
    "model_hash",
    "config_hash",
    "code_hash",
    "run_id",
    "strategy_distribution",
    "strategy_version",
]


def _manifest(path: Path) -> dict[str, Any] | str:
    """The manifest at ``path``, or what is wrong with it."""
    try:
        with open(path, "rb") as f:
            text = f.read(MAX_MANIFEST_BYTES + 1)
        if len(text) > MAX_MANIFEST_BYTES:
            return f"larger than {MAX_MANIFEST_BYTES // 2**20} MiB, so not a manifest"
        doc = json.loads(text)
    except IsADirectoryError:
        return "it is a folder, not a file"
    except OSError as exc:
        return f"cannot read it ({exc.strerror or exc})"
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        return f"not valid JSON ({_first_line(exc)})"
    if not isinstance(doc, dict):
        return f"not a JSON object but {type(doc).__name__}"
    status = doc.get("status")
    if status not in STATUSES:
        return (
            "it has no 'status'"
            if status is None
            else f"its status {_short(repr(status), 30)} is not one of {', '.join(STATUSES)}"
        )
    return doc


def read_manifests(path: str | Path) -> pd.DataFrame:
    """One row per run manifest (status ``running``, ``complete`` or ``failed``); manifests that
    cannot be read are skipped with a :class:`ResultsWarning`. The partition is taken from the
    manifest's folder, which is where its files are."""
    rows = []
    runs = Path(path) / "runs"
    for folder in _partition_dirs(runs) if runs.is_dir() else ():
        manifest = folder / "manifest.json"
        try:
            if not manifest.exists() and not manifest.is_symlink():
                continue
        except OSError:
            pass  # cannot even stat it: _manifest() says why
        doc = _manifest(manifest)
        if isinstance(doc, str):
            _warn(f"skipped run manifest {manifest}: {doc}")
            continue
        part = dict(p.name.split("=", 1) for p in (folder.parent.parent, folder.parent, folder))
        rows.append({**part, "seed": int(part["seed"]), **{k: doc.get(k) for k in _RUN_COLUMNS[3:]}})
    return pd.DataFrame(rows, columns=_RUN_COLUMNS)


# --where -----------------------------------------------------------------------------------------

_OPS = {"Eq": "__eq__", "NotEq": "__ne__", "Lt": "__lt__", "LtE": "__le__", "Gt": "__gt__", "GtE": "__ge__"}
#: pyarrow crashes (segfaults) evaluating filters of some ten thousand comparisons; a filter typed
#: on a command line has a few.
MAX_COMPARISONS = 1000
_HOLDS = {
    "integer": "integers; compare it with a number",
    "number": "numbers; compare it with a number",
    "text": "text; compare it with a string in quotes",
    "bool": "True/False; compare it with True or False",
}
_ACCEPTS = {"integer": {"integer", "number"}, "number": {"integer", "number"}, "text": {"text"}}


def _column_kind(t: pa.DataType) -> str | None:
    if pa.types.is_dictionary(t):
        return _column_kind(t.value_type)
    if pa.types.is_boolean(t):
        return "bool"
    if pa.types.is_integer(t):
        return "integer"
    if pa.types.is_floating(t) or pa.types.is_decimal(t):
        return "number"
    if pa.types.is_string(t) or pa.types.is_large_string(t):
        return "text"
    return None  # other types (none in relaysim's tables): pyarrow decides


def _value_kind(value: object) -> str | None:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "text"
    return None


def parse_where(text: str, schema: pa.Schema | None = None, table: str = "the table"):
    """A pyarrow dataset filter from a small Python-like expression, e.g.
    ``strategy == 'capf' and seed in [1, 2] and time_s >= 100``. Names are columns (partition
    columns included, so filters on them prune whole folders); values are literals.

    With the table's ``schema``, every column must exist and be compared with a value of its
    kind (numbers with numbers, text with strings). Every mistake is one-line ResultsError."""
    shown = _short(text)

    def check(column: str, value: object, node: ast.expr) -> None:
        kind = _value_kind(value)
        if kind is None:
            raise ResultsError(
                f"--where: compare '{column}' with a number or a string in quotes, "
                f"not {_short(ast.unparse(node), 40)}"
            )
        if isinstance(value, int) and not _INT64[0] <= value <= _INT64[1]:
            raise ResultsError(
                f"--where: the integer {_short(str(value), 30)} is too large (integers must fit in "
                "64 bits; write e.g. 1e30 for a floating-point number)"
            )
        if schema is None or column not in schema.names:
            return
        held = _column_kind(schema.field(column).type)
        if held is not None and kind not in _ACCEPTS.get(held, {held}):
            raise ResultsError(
                f"--where: column '{column}' holds {_HOLDS[held]}, not {_short(repr(value), 30)}"
            )

    def literal(column: str, node: ast.expr) -> object:
        if isinstance(node, ast.Name):
            raise ResultsError(
                f"--where: {_short(node.id, 30)} is not a value; put text in quotes "
                f"({column} == '{_short(node.id, 30)}')"
            )
        try:
            return ast.literal_eval(node)
        except ValueError:
            raise ResultsError(
                f"--where: compare '{column}' with a number or a string in quotes, "
                f"not {_short(ast.unparse(node), 40)}"
            ) from None

    def comparison(node: ast.Compare):
        left, op, right = node.left, node.ops[0], node.comparators[0]
        if not isinstance(left, ast.Name):
            raise ResultsError(f"--where: the left side of a comparison must be a column name: {shown!r}")
        column = left.id
        if schema is not None and column not in schema.names:
            raise ResultsError(
                f"--where: no column '{column}' in {table}{columns_hint(column, schema.names)}"
            )
        field = ds.field(column)
        value = literal(column, right)
        if isinstance(op, (ast.In, ast.NotIn)):
            if not isinstance(value, (list, tuple, set)):
                raise ResultsError(
                    f"--where: 'in' needs a list in brackets, e.g. {column} in [1, 2], "
                    f"not {_short(repr(value), 30)}"
                )
            for v in value:
                check(column, v, ast.Constant(v))
            # An empty list matches nothing; pyarrow cannot type an empty value set.
            expr = field.isin(list(value)) if value else ds.scalar(False)
            return ~expr if isinstance(op, ast.NotIn) else expr
        name = type(op).__name__
        if name not in _OPS:
            raise ResultsError(f"--where: unsupported comparison {name} in {shown!r}")
        check(column, value, right)
        return getattr(field, _OPS[name])(value)

    def build(node):
        # A run of 'not's is collapsed here, not recursed into: a few thousand of them parse
        # fine but would overflow the recursion limit (and pyarrow's stack).
        negate = False
        while isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            negate, node = not negate, node.operand
        if isinstance(node, ast.BoolOp):
            parts = [build(v) for v in node.values]
            # Joined as a balanced tree: depth log2(n), not n.
            while len(parts) > 1:
                pairs = [parts[i : i + 2] for i in range(0, len(parts), 2)]
                parts = [
                    p[0] if len(p) == 1 else (p[0] & p[1]) if isinstance(node.op, ast.And) else (p[0] | p[1])
                    for p in pairs
                ]
            out = parts[0]
        elif isinstance(node, ast.Compare) and len(node.ops) == 1:
            out = comparison(node)
        else:
            raise ResultsError(
                f"--where: cannot read {_short(ast.unparse(node))!r}; use comparisons joined by and/or/not"
            )
        return ~out if negate else out

    too_deep = ResultsError(f"--where: {shown!r} is nested too deeply; simplify it")
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, ValueError) as exc:  # ValueError: a NUL character
        message = exc.msg if isinstance(exc, SyntaxError) else str(exc)
        raise ResultsError(f"--where: {shown!r} is not a valid expression ({message})") from None
    except (RecursionError, MemoryError):
        raise too_deep from None
    comparisons = sum(isinstance(n, ast.Compare) for n in ast.walk(tree))
    if comparisons > MAX_COMPARISONS:
        raise ResultsError(
            f"--where: {comparisons:,} comparisons is too many (at most {MAX_COMPARISONS:,}); "
            "use 'column in [...]' for many values"
        )
    try:
        return build(tree.body)
    except RecursionError:
        raise too_deep from None
    except (pa.ArrowException, TypeError, ValueError, OverflowError) as exc:
        raise ResultsError(f"--where: cannot use {shown!r}: {_first_line(exc)}") from None


# query -------------------------------------------------------------------------------------------

AGGREGATES = ("mean", "min", "max", "sum", "count", "std", "median")
#: Aggregates that need numbers; count, min and max work on text too.
NUMERIC_AGGREGATES = ("mean", "sum", "std", "median")
_NOT_COMPLETE = {
    "running": "running or killed",
    "failed": "failed",
    "partial": "its files differ from its manifest",
    "missing": "no readable manifest",
}


def _partition_of(path: str, base: Path) -> str:
    return Path(path).parent.relative_to(base).as_posix()


def _incomplete_runs(root: Path, table: str, dataset: ds.Dataset, condition=None) -> dict[str, str]:
    """The runs a query of ``table`` (``dataset``, with ``condition``) covers that are not
    complete: partition -> ``running``, ``failed``, ``partial`` or ``missing`` (see
    ``run_status_at``). Both the runs with files in the table and those with only a manifest
    (a failed run has no summary) count, as far as ``condition`` prunes partitions."""
    parts = {_partition_of(f.path, root / table) for f in dataset.get_fragments(condition)}
    runs = root / "runs"
    listed = [d.relative_to(runs).as_posix() for d in _partition_dirs(runs)] if runs.is_dir() else []
    if listed:
        # A dataset of the manifests' partitions that is never read (the paths need not be
        # files): pyarrow prunes it with the partition part of condition, as it does a table.
        values = [dict(kv.split("=", 1) for kv in part.split("/")) for part in listed]
        pruned = ds.FileSystemDataset.from_paths(
            listed,
            schema=dataset.schema,
            format=ds.ParquetFileFormat(),
            filesystem=pafs.LocalFileSystem(),
            partitions=[
                (ds.field("scenario") == v["scenario"])
                & (ds.field("strategy") == v["strategy"])
                & (ds.field("seed") == int(v["seed"]))
                for v in values
            ],
        )
        parts |= {f.path for f in pruned.get_fragments(condition)}
    status = {part: run_status_at(root, part) for part in sorted(parts)}
    return {part: s for part, s in status.items() if s != "complete"}


def warn_incomplete(root: Path, table: str, dataset: ds.Dataset, condition=None) -> None:
    """A :class:`ResultsWarning` naming the runs of ``table`` (as far as ``condition`` prunes
    partitions) that are not complete, if any (see :func:`_incomplete_runs`)."""
    unfinished = _incomplete_runs(root, table, dataset, condition)
    if unfinished:
        listed = [f"{part} ({_NOT_COMPLETE.get(s, s)})" for part, s in unfinished.items()]
        more = f", and {len(listed) - 10} more" if len(listed) > 10 else ""
        runs = "1 run is" if len(listed) == 1 else f"{len(listed)} runs are"
        _warn(
            f"{runs} not complete in {root} (their rows may be missing or partial): "
            f"{', '.join(listed[:10])}{more}"
        )


def _names(option: str, names: list[str] | None) -> list[str]:
    """The column names of ``--group-by`` or ``--metrics``: none empty, none twice."""
    names = [n.strip() for n in names or []]
    if names and not any(names):
        raise ResultsError(f"{option}: no column given; give comma-separated names")
    if any(not n for n in names):
        raise ResultsError(
            f"{option}: an empty column name in {_short(','.join(names), 60)!r}; give comma-separated names"
        )
    twice = next((n for i, n in enumerate(names) if n in names[:i]), None)
    if twice is not None:
        raise ResultsError(f"{option}: {_short(twice, 40)!r} is given twice")
    return names


def _metric(text: str) -> tuple[str, str]:
    """(aggregate, column) of ``column`` (the mean) or ``agg(column)``."""
    match = re.fullmatch(r"(\w+)\s*\(\s*(\w+)\s*\)", text)
    return (match.group(1), match.group(2)) if match else ("mean", text)


def query(
    path: str | Path,
    table: str = "summary",
    where: str | None = None,
    group_by: list[str] | None = None,
    metrics: list[str] | None = None,
) -> pd.DataFrame:
    """Rows of a results table, filtered (pushed down to the partitions), optionally grouped.

    ``metrics`` are ``column`` (mean) or ``agg(column)`` with agg one of ``AGGREGATES``. With
    ``group_by`` or ``metrics``, only the columns they name are read. Runs in the query that
    are not complete are named in a :class:`ResultsWarning`."""
    if table not in TABLES:
        raise ResultsError(f"unknown table '{table}'; tables: {', '.join(TABLES)}")
    root = Path(path)
    if not (root / table).is_dir():
        raise ResultsError(f"{root}: no '{table}' table (is this a relaysim results folder?)")
    group_by, metrics = _names("--group-by", group_by), _names("--metrics", metrics)
    dataset = open_table(root, table)
    held = dataset.schema.names
    condition = parse_where(where, dataset.schema, table) if where else None
    for col in group_by or []:
        if col not in held:
            raise ResultsError(f"--group-by: no column '{col}' in {table}{columns_hint(col, held)}")
    named: dict[str, tuple[str, str]] = {}
    for m in metrics or []:
        agg, col = _metric(m)
        if agg not in AGGREGATES:
            raise ResultsError(f"--metrics: unknown aggregate '{agg}'; use one of {', '.join(AGGREGATES)}")
        if col not in held:
            raise ResultsError(f"--metrics: no column '{col}' in {table}{columns_hint(col, held)}")
        name = f"{agg}_{col}"
        if name in named:
            raise ResultsError(f"--metrics: {m!r} is {agg}({col}), given twice")
        if name in (group_by or []):
            raise ResultsError(f"--metrics: {m!r} would be named '{name}', a --group-by column")
        named[name] = (col, agg)
    needed = (
        None
        if not group_by and not metrics
        else list(dict.fromkeys([*(group_by or []), *(c for c, _ in named.values())]))
    )
    df = _to_pandas(dataset, root / table, condition, needed)
    warn_incomplete(root, table, dataset, condition)
    if not metrics:
        return df if not group_by else df.groupby(group_by, as_index=False).size()
    for col, agg in named.values():
        if agg in NUMERIC_AGGREGATES and not pd.api.types.is_numeric_dtype(df[col]):
            held_kind = "text" if pd.api.types.is_string_dtype(df[col]) else f"{df[col].dtype} values"
            raise ResultsError(
                f"--metrics: column '{col}' holds {held_kind}, not numbers; {agg} needs a numeric column "
                "(count, min and max work on any)"
            )
    try:
        if group_by:
            return df.groupby(group_by, as_index=False).agg(**named)
        return pd.DataFrame({k: [df[c].agg(a)] for k, (c, a) in named.items()})
    except (TypeError, ValueError) as exc:  # e.g. min of a column mixing numbers and text
        raise ResultsError(f"--metrics: cannot compute {', '.join(metrics)}: {_first_line(exc)}") from None
