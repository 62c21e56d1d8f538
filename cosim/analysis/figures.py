"""Writing a matplotlib figure to a file so that a failed write is an error: the PNG is drawn in
memory, then written and flushed through an unbuffered file whose every error is raised (matplotlib
writing to the path itself lost the error of a full device: `cosim plot LOG --out /dev/full` said
"wrote /dev/full", exit 0). A file is written beside the path and renamed onto it (cosim.run.output.replacing), so
a write that fails (a full disk) leaves no half-written PNG and keeps the file that was there."""

from __future__ import annotations

import io
from pathlib import Path

from cosim.errors import CosimError
from cosim.run.output import replacing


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
    data = memoryview(buf.getbuffer())
    try:
        with replacing(path) as target, open(target, "wb", buffering=0) as f:
            while data:
                data = data[f.write(data):]
    except OSError as exc:
        raise CosimError(f"{what}: cannot write {path}: {exc.strerror or exc}") from None
    return path
