"""The columns of a recorded trace row and of a link row: shared by the engine, which writes
them in compiled code, and the recorder, which names them in Parquet."""

from __future__ import annotations

#: Columns of a recorded trace row before the strategy's info values. ``throughput_bps`` is psi
#: (eq. 10), ``flow_bps`` and ``fair_bps`` the end-to-end metrics (docs/model.md), all achieved.
TRACE_BASE = (
    "tick",
    "time_s",
    "relay_x_m",
    "relay_y_m",
    "heading_deg",
    "throughput_bps",
    "planned_throughput_bps",
    "sum_csi",
    "flow_bps",
    "fair_bps",
)
#: Columns of one link's row, per recorded period.
LINK_COLUMNS = ("csi", "csi_reported", "rate_bps", "distance_m", "csi_age_s")
