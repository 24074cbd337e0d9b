"""Cache files written whole or not at all: a temporary file in the same folder, then renamed.

Sweep workers making the same cached array at once never read half a file; a cache that cannot be
written (read-only home, full disk) is skipped, and the arrays are simply made again next time.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


def write_npz_atomically(path: Path, **arrays: np.ndarray) -> None:
    """``np.savez(path, **arrays)``, atomically; nothing (and no error) when the folder is not writable."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **arrays)
        os.replace(tmp, path)
    except OSError:
        Path(tmp).unlink(missing_ok=True)
