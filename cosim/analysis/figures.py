"""Writing a matplotlib figure to a file so that a failed write is an error: the PNG is drawn in
memory, then written and flushed through an unbuffered file whose every error is raised (matplotlib
writing to the path itself lost the error of a full device: `cosim plot LOG --out /dev/full` said
"wrote /dev/full", exit 0)."""

from __future__ import annotations

import io
import os
from pathlib import Path

from cosim.errors import CosimError


def save_figure(fig, path: str | Path, dpi: int = 110, what: str = "--out") -> Path:
    """Draw `fig` (tight layout) into `path` as PNG, close it, return the path; a write that fails
    (a full disk, a folder that cannot be made) is a CosimError naming `what` and the path."""
    import matplotlib.pyplot as plt

    path = Path(path)
    try:
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb", buffering=0) as f:
            data = memoryview(buf.getbuffer())
            while data:
                data = data[f.write(data):]
            if path.is_file():
                os.fsync(f.fileno())
    except OSError as exc:
        raise CosimError(f"{what}: cannot write {path}: {exc.strerror or exc}") from None
    return path
