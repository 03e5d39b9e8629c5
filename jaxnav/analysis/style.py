"""The one look of every jaxnav figure: sized for a two-column journal page.

Fonts readable at column width (8 pt body, 7 pt ticks), a colour-blind-safe cycle (Okabe and
Ito, 2008), constrained layout, embeddable fonts in vector output, and axis labels with units
for the configuration's keys. Figures never restyle themselves: they call ``figure``,
``save`` and ``axis_label``.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from cycler import cycler  # noqa: E402

from jaxnav.engine import config, rundir  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# Okabe-Ito without black (black is kept for references such as setpoints and centerlines).
PALETTE = ["#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442"]
REFERENCE = "black"
COLUMN_IN = 3.5  # one column of a two-column page [in]
PAGE_IN = 7.16  # full page width [in]

RC = {
    "font.size": 8,
    "axes.labelsize": 8,
    "axes.titlesize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "legend.frameon": False,
    "axes.prop_cycle": cycler(color=PALETTE),
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": False,
    "lines.linewidth": 1.0,
    "lines.markersize": 4,
    "figure.constrained_layout.use": True,
    "figure.dpi": 100,
    "savefig.dpi": 300,
    "pdf.fonttype": 42,  # TrueType: editable text, accepted by journals
    "ps.fonttype": 42,
    "image.cmap": "gray",
}


def apply() -> None:
    """Set the style for everything drawn from now on (labels and legends read it late)."""
    plt.rcParams.update(RC)


def figure(
    nrows: int = 1,
    ncols: int = 1,
    width_in: float = COLUMN_IN,
    height_in: float | None = None,
    **kwargs: Any,
) -> tuple[Figure, Any]:
    """A styled figure and its axes; ``height_in`` defaults to 4:3 panels.

    Args:
        nrows: rows of panels.
        ncols: columns of panels.
        width_in: the figure's width [in]; default one column (``COLUMN_IN``), ``PAGE_IN``
            for the full page.
        height_in: the figure's height [in]; default 4:3 panels,
            ``width_in * 0.75 * nrows / ncols``.
        **kwargs: passed on to ``plt.subplots`` (``sharex``, ``squeeze``, ...).

    Returns:
        ``(fig, axes)``, as ``plt.subplots`` returns them; ``axes`` is one ``Axes`` for a
        single panel (unless ``squeeze=False``), else an array of them.
    """
    apply()
    height = height_in if height_in is not None else width_in * 0.75 * nrows / ncols
    return plt.subplots(nrows, ncols, figsize=(width_in, height), **kwargs)


def save(fig: Figure, stem: Path) -> list[Path]:
    """Write ``stem.pdf`` (vector) and ``stem.png``; close the figure. Axes titles wider
    than the figure (a grid point named by many parameters) wrap onto a second line.

    Each file is written all at once (``rundir.write_atomic``), so a killed process leaves
    no half file.

    Args:
        fig: the figure to write; it is closed afterwards.
        stem: the files' path without a suffix (``RUN_DIR/figures/robot_paths_p00``); its
            directory is created if missing.

    Returns:
        The two files written: ``[stem.pdf, stem.png]``.
    """
    for ax in fig.axes:
        ax.title.set_wrap(True)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".pdf"), stem.with_suffix(".png")]
    for p in paths:  # all at once (a temporary, then a rename): a kill leaves no half file
        buf = io.BytesIO()
        fig.savefig(buf, format=p.suffix[1:])
        rundir.write_atomic(p, buf.getvalue())
    plt.close(fig)
    return paths


UNITS = config.UNIT_SUFFIXES  # unit of a key, read from its suffix
KNOWN = {
    "cluster_size": "cluster size $d_i$ (m)",
    "noise.dropout_prob": "packet dropout probability",
    "noise.latency_s": "servo latency (s)",
    "noise.sensor_sigma": "sensor noise (scalar units)",
    "noise.banding_sigma": "print banding (scalar units)",
}


def axis_label(key: str) -> str:
    """A swept key as an axis label with its unit, read from the key's unit suffix.

    Args:
        key: a configuration key, dotted or not (``noise.latency_s``, ``cluster_size``).

    Returns:
        The label: a hand-written one for the keys of ``KNOWN``, else the key's last
        component with underscores as spaces and its longest unit suffix
        (``config.UNIT_SUFFIXES``) as ``(unit)``, e.g. ``goal radius (m)``; without a unit
        suffix just the words.
    """
    if key in KNOWN:
        return KNOWN[key]
    name = key.rsplit(".", 1)[-1]
    for suffix in sorted(UNITS, key=len, reverse=True):
        if name.endswith(suffix):
            return f"{name[: -len(suffix)].replace('_', ' ')} ({UNITS[suffix]})"
    return name.replace("_", " ")
