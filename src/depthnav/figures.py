"""Writing matplotlib figures: headless backend, one-line errors, figures always closed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from depthnav.errors import DepthnavError


def pyplot() -> Any:
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, out: Path, dpi: int = 110) -> None:
    """Save ``fig`` to ``out`` as PNG and close it; an unwritable path is a DepthnavError."""
    import matplotlib.pyplot as plt

    try:
        fig.savefig(out, dpi=dpi)
    except OSError as exc:
        raise DepthnavError(f"cannot write {out} ({exc.strerror}); choose a writable --png path") from None
    finally:
        plt.close(fig)
