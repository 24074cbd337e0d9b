"""One writer per result store: an OS file lock beside the store, held for the whole run.

The lock is ``<store>.lock`` (an ``flock`` through :mod:`filelock`), next to the store
rather than inside it, so replacing the store (``--overwrite``) never drops it.  The
kernel releases it when the holding process exits or is killed, so a crashed run never
blocks the next one.  Its holder writes who it is (pid, host, start time) to the sidecar
``<store>.lock.info`` so that a refused writer can name it; the lock file itself carries
no information and stays in place after release (deleting it while a process waits on
it would let two processes lock two different files of one name).
"""
from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

from foldframe.errors import StoreBusyError


def lock_path(store: str | Path) -> Path:
    """``<store>.lock``, beside the store."""
    store = Path(store)
    return store.with_name(store.name + ".lock")


def info_path(store: str | Path) -> Path:
    """``<store>.lock.info``: JSON ``{"pid", "host", "since"}`` of the process holding the lock."""
    store = Path(store)
    return store.with_name(store.name + ".lock.info")


class StoreLock:
    """Exclusive, non-blocking lock on one store (a context manager).

    ``acquire`` either takes the lock at once or raises :class:`StoreBusyError` naming the
    store and the process that holds it.
    """

    def __init__(self, store: str | Path) -> None:
        self.store = Path(store)
        self._lock = FileLock(lock_path(self.store), timeout=0, thread_local=False)

    @property
    def held(self) -> bool:
        return self._lock.is_locked

    def acquire(self) -> None:
        self.store.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._lock.acquire(timeout=0)
        except Timeout:
            raise StoreBusyError(f"{self.store}: being written by {describe_holder(self.store)}; "
                                 "wait for that run to finish (or stop it) before writing this store") from None
        write_json_atomic(info_path(self.store), {"pid": os.getpid(), "host": socket.gethostname(),
                                            "since": time.strftime("%Y-%m-%d %H:%M:%S")})

    def release(self) -> None:
        if not self._lock.is_locked:
            return
        try:
            info_path(self.store).unlink(missing_ok=True)
        except OSError:
            pass
        self._lock.release()

    def __enter__(self) -> "StoreLock":
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def holder(store: str | Path) -> dict[str, Any] | None:
    """What the lock's sidecar says about its holder (None when there is none or it is unreadable)."""
    try:
        return json.loads(info_path(store).read_text())
    except (OSError, ValueError):
        return None


def describe_holder(store: str | Path) -> str:
    """``pid 1234 on host (since ...)``, or ``another process`` when the sidecar is not written yet."""
    info = holder(store)
    if not info:
        return "another process"
    return f"pid {info.get('pid')} on {info.get('host')} (since {info.get('since')})"


def writer_alive(store: str | Path) -> bool | None:
    """Whether a process is writing ``store`` now, without touching the lock.

    True or False when the sidecar names a process on this host (checked with signal 0),
    None when the holder is on another host (it cannot be checked from here), False
    when there is no sidecar.
    """
    info = holder(store)
    if not info:
        return False
    if info.get("host") != socket.gethostname() or os.name == "nt":  # os.kill(pid, 0) would end it there
        return None
    try:
        os.kill(int(info["pid"]), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, KeyError, ValueError, TypeError):
        return None
    return True


def write_json_atomic(path: str | Path, data: Any, **dumps: Any) -> None:
    """JSON ``data`` to ``path`` through a temporary file and ``os.replace``: a reader sees the
    old file or the new one, never half of one."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, **dumps))
    os.replace(tmp, path)
