"""Each primitive's error, once: its results column, summary columns, unit and labels.

A trial's error depends on what it navigates to (``jaxnav.model.navigation.PRIMITIVES``):
a feature's (ridge, trench, saddle) tracking RMS, a contour's level RMS (scalar units), or the
distance to an extremum. ``PRIMITIVE_ERRORS`` says, for each, which ``results.parquet``
column holds it, how ``jaxnav.engine.stats`` names its summary columns
(``{stem}_mean{unit}``, ``{stem}_p95{unit}``, ...), and how figures and tables show it: the
per-trial error (``label``) and the per-step sample behind it (``sample_label``), scaled by
``scale`` to the ``shown_unit``.
"""

from __future__ import annotations

import dataclasses

from jaxnav.model import navigation


@dataclasses.dataclass(frozen=True)
class ErrorColumn:
    """One primitive's error.

    Attributes:
        column: the ``results.parquet`` column that holds it.
        stem: the stem of its summary columns: ``{stem}_mean{unit}``,
            ``{stem}_median{unit}``, ...
        unit: the unit suffix of the column and its summary columns (``"_m"``, or ``""`` for
            none).
        primitive: the primitive it is the error of: ``navigation.FEATURE``, ``EXTREMUM`` or
            ``CONTOUR``.
        name: the per-trial error, in words.
        sample: the per-step sample the error is made of, in words.
        shown_unit: the unit figures and tables show it in.
        scale: the factor from the results' unit to ``shown_unit``.
    """

    column: str  # results.parquet column
    stem: str  # summary columns: {stem}_mean{unit}, {stem}_median{unit}, ...
    unit: str  # unit suffix of the column and its summary columns ("_m", or "" for none)
    primitive: int  # navigation.FEATURE, EXTREMUM or CONTOUR
    name: str  # the per-trial error, in words
    sample: str  # the per-step sample the error is made of, in words
    shown_unit: str  # the unit figures and tables show it in
    scale: float  # results unit -> shown_unit

    @property
    def label(self) -> str:
        """Axis label of the per-trial error: ``tracking RMS (mm)``."""
        return f"{self.name} ({self.shown_unit})"

    @property
    def sample_label(self) -> str:
        """Axis label of the per-step sample: ``|tracking error| (mm)``."""
        return f"{self.sample} ({self.shown_unit})"

    def summary_column(self, statistic: str) -> str:
        """The summary column of a statistic.

        Args:
            statistic: the statistic's name in the column: ``mean``, ``mean_lo``,
                ``mean_hi``, ``median``, ``std`` or ``p95`` (``jaxnav.engine.stats.describe``).

        Returns:
            The column's name, ``{stem}_{statistic}{unit}``.
        """
        return f"{self.stem}_{statistic}{self.unit}"


# Tracking RMS first: the error of the paper's experiments, and the summary's default.
PRIMITIVE_ERRORS = (
    ErrorColumn(
        "tracking_rms_m",
        "tracking_rms",
        "_m",
        navigation.FEATURE,
        "tracking RMS",
        "|tracking error|",
        "mm",
        1e3,
    ),
    ErrorColumn(
        "level_rms",
        "level_rms",
        "",
        navigation.CONTOUR,
        "level RMS",
        "|level error|",
        "scalar units",
        1.0,
    ),
    ErrorColumn(
        "extremum_dist_m",
        "extremum_dist",
        "_m",
        navigation.EXTREMUM,
        "distance to the extremum",
        "distance to the extremum",
        "mm",
        1e3,
    ),
)
BY_PRIMITIVE = {e.primitive: e for e in PRIMITIVE_ERRORS}
