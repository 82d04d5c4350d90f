"""A worker process ends when the process that started it dies, whatever killed it.

``kill -9`` of the daemon (or of ``seapath replay``) runs no handler: nothing
tells its smoother or solution worker to stop, and a worker blocked on its input
queue, or caught in a long gtsam update, would stay behind (with multiprocessing's
resource tracker, which lives as long as a worker holds its pipe). Each worker
calls :func:`exit_with_parent` first: a thread looks every ``POLL_S`` whether the
worker has been re-parented (its parent pid changed: the parent is gone) and ends
the process at once, ``os._exit``, the way the parent ended: no clean-up that could
block. Polling the parent pid, not Linux's ``PR_SET_PDEATHSIG``: that signal follows
the *thread* that started the child, and the smoother is restarted from the
processing thread, not the main one.
"""
from __future__ import annotations

import os
import threading
import time

POLL_S = 0.25
EXIT_STATUS = 70            # EX_SOFTWARE: not a clean stop


def exit_with_parent(poll_s: float = POLL_S) -> threading.Thread:
    """Start the watch in this (worker) process; returns its daemon thread."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(EXIT_STATUS)

    th = threading.Thread(target=watch, name="parent-watch", daemon=True)
    th.start()
    return th
