"""Reading a results folder back: ``load_results(path)`` -> tidy pandas DataFrames.

The folder is a plain Hive-partitioned Parquet dataset (see :mod:`relaysim.recorder`); this
module only saves typing. pandas (``pd.read_parquet("results/trace")``), pyarrow and DuckDB
(``read_parquet('results/trace/**/*.parquet', hive_partitioning = true)``) read it directly.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds

from relaysim.errors import ResultsError
from relaysim.recorder import TABLES

PARTITIONS = ["scenario", "strategy", "seed"]


@dataclass(frozen=True)
class Results:
    """The tables of a results folder. ``links`` carries the node name of each link."""

    trace: pd.DataFrame
    links: pd.DataFrame
    summary: pd.DataFrame
    link_summary: pd.DataFrame
    runs: pd.DataFrame  # one row per run manifest: status, error, provenance


def read_table(path: str | Path, table: str, filter=None, columns: list[str] | None = None) -> pd.DataFrame:
    """One table of a results folder as a DataFrame (empty if the folder has none of it).

    ``filter`` is a pyarrow dataset expression, pushed down to the partitions, e.g.
    ``pyarrow.dataset.field("strategy") == "capf"``.
    """
    folder = Path(path) / table
    if not folder.is_dir():
        return pd.DataFrame()
    dataset = ds.dataset(folder, format="parquet", partitioning="hive")
    # Strategies record different info columns: read with the union of every file's columns
    # (a plain dataset would take the first file's and drop the others').
    schema = pa.unify_schemas([dataset.schema, *(f.physical_schema for f in dataset.get_fragments())])
    dataset = ds.dataset(folder, schema=schema, format="parquet", partitioning="hive")
    return dataset.to_table(filter=filter, columns=columns).to_pandas()


def load_results(path: str | Path = "results", filter=None) -> Results:
    """All tables of the results folder at ``path``. Raises :class:`ResultsError` if there are
    none."""
    root = Path(path)
    if not root.is_dir() or not any((root / t).is_dir() for t in TABLES):
        raise ResultsError(f"{root}: not a relaysim results folder (no {', '.join(TABLES)} tables)")
    try:
        tables = {t: read_table(root, t, filter) for t in TABLES}
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{root}: cannot read results: {exc}") from None
    links, names = tables["links"], tables["link_summary"]
    if not links.empty and not names.empty:
        keys = [*PARTITIONS, "link"]
        tables["links"] = links.merge(names[[*keys, "node"]], on=keys, how="left")
    return Results(**tables, runs=read_manifests(root))


def read_manifests(path: str | Path) -> pd.DataFrame:
    """One row per run manifest (status ``running``, ``complete`` or ``failed``)."""
    rows = []
    for manifest in sorted(Path(path).glob("runs/scenario=*/strategy=*/seed=*/manifest.json")):
        doc = json.loads(manifest.read_text())
        part = dict(kv.split("=", 1) for kv in doc["partition"].split("/"))
        rows.append(
            {
                **part,
                "seed": int(part["seed"]),
                "status": doc["status"],
                "error": doc.get("error"),
                "scenario_hash": doc.get("scenario_hash"),
                "strategy_distribution": doc.get("strategy_distribution"),
                "strategy_version": doc.get("strategy_version"),
            }
        )
    return pd.DataFrame(rows)


_OPS = {"Eq": "__eq__", "NotEq": "__ne__", "Lt": "__lt__", "LtE": "__le__", "Gt": "__gt__", "GtE": "__ge__"}


def parse_where(text: str):
    """A pyarrow dataset filter from a small Python-like expression, e.g.
    ``strategy == 'capf' and seed in [1, 2] and time_s >= 100``. Names are columns (partition
    columns included, so filters on them prune whole folders); values are literals."""
    import ast

    import pyarrow.dataset as pds

    def build(node):
        if isinstance(node, ast.BoolOp):
            parts = [build(v) for v in node.values]
            out = parts[0]
            for p in parts[1:]:
                out = (out & p) if isinstance(node.op, ast.And) else (out | p)
            return out
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return ~build(node.operand)
        if isinstance(node, ast.Compare) and len(node.ops) == 1:
            left, op, right = node.left, node.ops[0], node.comparators[0]
            if not isinstance(left, ast.Name):
                raise ResultsError(f"--where: the left side of a comparison must be a column name: {text!r}")
            field = pds.field(left.id)
            value = ast.literal_eval(right)
            if isinstance(op, (ast.In, ast.NotIn)):
                expr = field.isin(list(value))
                return ~expr if isinstance(op, ast.NotIn) else expr
            name = type(op).__name__
            if name not in _OPS:
                raise ResultsError(f"--where: unsupported comparison {name} in {text!r}")
            return getattr(field, _OPS[name])(value)
        raise ResultsError(
            f"--where: cannot read {ast.unparse(node)!r}; use comparisons joined by and/or/not"
        )

    try:
        tree = ast.parse(text, mode="eval")
        return build(tree.body)
    except ResultsError:
        raise
    except (SyntaxError, ValueError) as exc:
        raise ResultsError(f"--where: {text!r} is not a valid expression ({exc})") from None


AGGREGATES = ("mean", "min", "max", "sum", "count", "std", "median")


def query(
    path: str | Path,
    table: str = "summary",
    where: str | None = None,
    group_by: list[str] | None = None,
    metrics: list[str] | None = None,
) -> pd.DataFrame:
    """Rows of a results table, filtered (pushed down to the partitions), optionally grouped.

    ``metrics`` are ``column`` (mean) or ``agg(column)`` with agg one of ``AGGREGATES``."""
    import re

    if table not in TABLES:
        raise ResultsError(f"unknown table '{table}'; tables: {', '.join(TABLES)}")
    root = Path(path)
    if not (root / table).is_dir():
        raise ResultsError(f"{root}: no '{table}' table (is this a relaysim results folder?)")
    condition = parse_where(where) if where else None
    try:
        df = read_table(root, table, filter=condition)
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{root}: cannot read {table}: {exc}") from None
    for col in group_by or []:
        if col not in df.columns:
            raise ResultsError(f"--group-by: no column '{col}' in {table}; columns: {', '.join(df.columns)}")
    if not metrics:
        return df if not group_by else df.groupby(group_by, as_index=False).size()
    named = {}
    for m in metrics:
        match = re.fullmatch(r"(\w+)\((\w+)\)|(\w+)", m.strip())
        agg, col = (match.group(1), match.group(2)) if match and match.group(1) else ("mean", m.strip())
        if agg not in AGGREGATES:
            raise ResultsError(f"--metrics: unknown aggregate '{agg}'; use one of {', '.join(AGGREGATES)}")
        if col not in df.columns:
            raise ResultsError(f"--metrics: no column '{col}' in {table}; columns: {', '.join(df.columns)}")
        named[f"{agg}_{col}"] = (col, agg)
    if group_by:
        return df.groupby(group_by, as_index=False).agg(**named)
    return pd.DataFrame({k: [df[c].agg(a)] for k, (c, a) in named.items()})
