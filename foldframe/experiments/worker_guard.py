"""Pool workers that end when the process that started them dies, however it died.

A ``kill -9`` of ``foldframe run`` (a sweep) or of ``foldframe fit`` gives its process pool no
chance to stop its workers, and neither :mod:`concurrent.futures` nor :mod:`multiprocessing`
stops them: a worker busy with a run finishes it, then waits for a next task that never comes,
for ever (a worker holds both ends of the pool's queues, so it never reads an end of file).
What :mod:`multiprocessing` does give every child it starts, with the fork, spawn and forkserver
methods alike, is a sentinel of its parent (``multiprocessing.parent_process().sentinel``: the
read end of a pipe whose write end only the parent holds, or the parent's process handle on
Windows), which becomes ready when the parent is gone.  Linux's ``prctl(PR_SET_PDEATHSIG)`` would
not do here: a forkserver worker's parent is the fork server, which outlives the caller.

:func:`exit_with_parent` (a pool's initializer calls it) watches that sentinel from a daemon
thread.  When the parent dies, an idle worker exits at once; a worker in a run (inside
:func:`running`) is sent SIGTERM, which stops the run as ``foldframe run`` stops on SIGTERM
(never in the middle of a snapshot's write: the committed snapshots and the checkpoint are kept,
and the next ``foldframe run`` or ``fit`` resumes from them), and exits once the run has returned,
or after ``grace_s`` seconds regardless.  The fork server and the resource tracker exit by
themselves when the last worker is gone.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from multiprocessing.connection import wait

#: set while this process is in a run (:func:`running`)
_in_run = threading.Event()
#: set when this process's run has returned (or none was running)
_run_returned = threading.Event()
_run_returned.set()


@contextmanager
def running() -> Iterator[None]:
    """Mark the block as a run: a parent's death stops it with SIGTERM instead of exiting at once."""
    _run_returned.clear()
    _in_run.set()
    try:
        yield
    finally:
        _in_run.clear()
        _run_returned.set()


def exit_with_parent(grace_s: float = 30.0) -> bool:
    """Start the watcher of this process's parent (a no-op in a process not started by
    :mod:`multiprocessing`); return whether it was started.

    grace_s : seconds a stopped run may take to return (it closes its store) before the process exits
    """
    parent = multiprocessing.parent_process()
    if parent is None:
        return False
    watcher = threading.Thread(target=_watch, args=(parent.sentinel, grace_s), name="foldframe-parent-watcher",
                               daemon=True)
    watcher.start()
    return True


def _watch(sentinel, grace_s: float) -> None:
    """Wait for the parent's death; stop the run in progress (if any) and exit."""
    wait([sentinel])
    if _in_run.is_set():
        os.kill(os.getpid(), signal.SIGTERM)  # handled in the main thread, between two snapshot writes
        _run_returned.wait(grace_s)
    os._exit(1)
