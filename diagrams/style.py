"""One matplotlib style for every kinrefine figure.

Okabe-Ito colours (safe for the common colour-vision deficiencies), labelled
axes with units, sizes legible at a single-column width (3.5 in) in print.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures are files; never open a window
import matplotlib.pyplot as plt

from kinrefine.models.files import atomic_write_bytes

OKABE_ITO = (
    "#0072B2",  # blue
    "#D55E00",  # vermillion
    "#009E73",  # bluish green
    "#E69F00",  # orange
    "#CC79A7",  # reddish purple
    "#56B4E9",  # sky blue
    "#F0E442",  # yellow
    "#000000",  # black
)

SINGLE_COLUMN_WIDTH = 3.5
"""Width of one column of a two-column paper [in]."""

DOUBLE_COLUMN_WIDTH = 7.16
"""Width of a full page in a two-column paper [in]."""

RC_PARAMS = {
    "axes.prop_cycle": matplotlib.cycler(color=OKABE_ITO),
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "font.size": 8,
    "axes.labelsize": 8,
    "axes.titlesize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "lines.linewidth": 1.2,
    "figure.dpi": 150,
    "savefig.dpi": 300,
    "savefig.bbox": "tight",
    "pdf.fonttype": 42,  # embed TrueType: editable text in the PDF
}


@contextlib.contextmanager
def paper_style():
    """Apply the kinrefine figure style within a ``with`` block."""
    with plt.rc_context(RC_PARAMS):
        yield


def save_figure(figure, path_without_suffix, formats=("png", "pdf")) -> list[Path]:
    """Save ``figure`` as vector PDF and PNG, each written atomically."""
    written = []
    base = Path(path_without_suffix)
    for suffix in formats:
        buffer = io.BytesIO()
        figure.savefig(buffer, format=suffix)
        written.append(
            atomic_write_bytes(base.with_suffix(f".{suffix}"), buffer.getvalue())
        )
    plt.close(figure)
    return written
