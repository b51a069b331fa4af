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
