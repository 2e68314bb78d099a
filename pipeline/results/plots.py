"""Saving the report stages' Matplotlib figures, one way for all."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt  # headless: falls back to the Agg backend


def save_figure(figure, path: Path, dpi: int, rect: tuple[float, float, float, float] | None = None) -> None:
    """Lay out (within ``rect`` of the figure, if given), save (PNG, no timestamp metadata: same
    figure, same bytes) and close ``figure``."""
    figure.tight_layout(rect=rect)
    figure.savefig(path, dpi=dpi, metadata={"Software": None})
    plt.close(figure)
