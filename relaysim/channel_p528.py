"""``channel.model: p528``: ITU-R P.528-5 as a tabulated channel model (relaysim/channel_models.py).

The basic transmission loss comes from the optional package ``p528`` through
:mod:`relaysim.p528_tables` (``pip install 'relaysim[p528]'``): built once per set of heights and
frequency on that module's refined distance nodes (nodes on each side of every radio horizon,
where P.528's loss jumps) and percentages, cached under the cache folder (``relaysim cache``),
then interpolated in compiled code by the engine and the planners. The round Earth is the default
geometry (P.528's distance is the great-circle distance). P.528 models what gets through beyond
the radio horizon (diffraction, troposcatter) on its own smooth Earth (effective radius 9257
km, not relaysim's 4/3 Earth), so relaysim's horizon does not cut its links (``horizon_cut``
false): its loss does.

Heights: P.528 covers terminals from 1.5 m to 20 km. A node below 1.5 m (the paper's ground
station is at 0 m) is computed at 1.5 m, P.528's lowest antenna; a terminal above 20 km is
refused in one line unless the scenario asks to clamp it (``model_params: {clamp_heights:
true}``: computed at 20 km, an optimistic reading for a relay at 21 km, and documented as such).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from relaysim.channel_models import TabulatedModel
from relaysim.errors import ScenarioError


class P528(TabulatedModel):
    """ITU-R P.528-5 (the ITU's air-to-ground and air-to-air curves), with its time variability."""

    name: ClassVar[str] = "p528"
    version: ClassVar[str] = "1"
    earth: ClassVar[str] = "sphere"
    horizon_cut: ClassVar[bool] = False
    step_m: float = 4_000.0  # loss_db's even grid (check_channel_model); runs use the refined nodes
    max_distance_m: float = 1_200_000.0

    def __init__(
        self,
        polarization: str = "vertical",
        clamp_heights: bool = False,
        time_variability: bool = True,
        grid_km: float = 4.0,
    ) -> None:
        from relaysim import p528_tables as t

        if not isinstance(polarization, str) or polarization not in t.POLARIZATIONS:
            raise ValueError(
                f"polarization must be one of {', '.join(t.POLARIZATIONS)}, got {polarization!r}"
            )
        for key, value in (("clamp_heights", clamp_heights), ("time_variability", time_variability)):
            if not isinstance(value, bool):
                raise ValueError(f"{key} must be true or false, got {value!r}")
        if isinstance(grid_km, bool) or not isinstance(grid_km, int | float) or not 0.5 <= grid_km <= 50:
            raise ValueError(f"grid_km must be a number from 0.5 to 50, got {grid_km!r}")
        self.polarization = polarization
        #: The even distance grid the table starts from (km, to 1200 km), refined beside each
        #: horizon and wherever the loss bends (p528_tables.build_table): coarser builds faster.
        self.grid_km = float(grid_km)
        self.clamp_heights = clamp_heights
        self.time_variability = time_variability
        self.percentages = tuple(float(x) for x in t.DEFAULT_P) if time_variability else (50.0,)

    def identity(self) -> dict[str, Any]:
        from relaysim import p528_tables as t

        return {**super().identity(), "packages": t.package_versions(), "format": t.TABLE_FORMAT_VERSION}

    def heights(self, h_1_m: float, h_2_m: float) -> tuple[float, float]:
        """The terminal heights P.528 is asked for (module docstring): at least 1.5 m, at most
        20 km when clamping, else a refusal in one line."""
        from relaysim import p528_tables as t

        out = []
        for h in (h_1_m, h_2_m):
            if h > t.H_MAX_M and not self.clamp_heights:
                raise ScenarioError(
                    f"channel model 'p528': P.528 covers heights up to 20 km and a terminal is at "
                    f"{h:g} m; fly at 20000 m or lower, or set channel.model_params.clamp_heights: true"
                )
            out.append(min(max(h, t.H_MIN_M), t.H_MAX_M))
        return out[0], out[1]

    def pair(self, h_1_m: float, h_2_m: float) -> tuple[float, float]:
        """The heights P.528 is asked for: :meth:`heights`, the lower 1 m down if they are equal
        (the package cannot take equal heights; 1 m in 20 km)."""
        h_1, h_2 = self.heights(h_1_m, h_2_m)
        return (h_2 - 1.0, h_2) if h_1 == h_2 else (h_1, h_2)

    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p) -> np.ndarray:
        from relaysim import p528_tables as t

        pair = self.pair(h_1_m, h_2_m)
        return t.loss_table(f_mhz, [pair], np.asarray(d_km), np.asarray(p), self.polarization)[0]

    def loss_table(self, pairs, f_mhz, progress=None):
        from relaysim import p528_tables as t

        asked = [self.pair(h_1, h_2) for h_1, h_2 in pairs]
        with _BuildBar(len(asked), f_mhz) as bar:  # shown only if the table is built, not read
            grid = np.arange(0.0, t.DEFAULT_D_KM[-1] + 1e-9, self.grid_km)
            table = t.cached_loss_table(f_mhz, asked, grid, self.percentages, self.polarization,
                                        progress or bar.update)  # fmt: skip
        return table.d_km, table.p, table.loss_db


class _BuildBar:
    """A progress bar on stderr for a P.528 table being built (rows: height pair x distance),
    opened at the first row, so a table read from the cache shows nothing."""

    def __init__(self, pairs: int, f_mhz: float) -> None:
        self.pairs, self.f_mhz = pairs, f_mhz
        self.bar = None

    def update(self, done: int, total: int) -> None:
        if self.bar is None:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            console = Console(stderr=True)
            console.print(
                f"building the ITU-R P.528 table for {self.pairs} links at {self.f_mhz:g} MHz "
                "(once: it is cached, see relaysim cache)"
            )
            self.bar = Progress(TextColumn("P.528"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                                console=console, transient=True)  # fmt: skip
            self.task = self.bar.add_task("", total=total)
            self.bar.start()
        self.bar.update(self.task, completed=done, total=total)

    def __enter__(self) -> _BuildBar:
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.stop()
