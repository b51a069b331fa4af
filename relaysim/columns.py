"""The columns of a recorded trace row and of a link row by name, for the recorder and readers of
results: the names of the layouts declared in :mod:`relaysim.layout` (where the engine, which
writes them in compiled code, takes their offsets from)."""

from __future__ import annotations

from relaysim.layout import LinkColumn, TraceBase, TraceEnergy

#: Columns of a recorded trace row before the strategy's info values (``TraceBase``).
TRACE_BASE = TraceBase.names()
#: Columns of one link's row, per recorded period (``LinkColumn``).
LINK_COLUMNS = LinkColumn.names()
#: Columns after TRACE_BASE when the energy model is on (``TraceEnergy``).
TRACE_ENERGY = TraceEnergy.names()
