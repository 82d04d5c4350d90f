"""The replay's second stage: heave, motion and the solution CSV in a process of their own.

Problem: a replay is one thread of Python, and on a machine with two cores half
of the machine idles. The chain after the MRU core, the navigator and the
smoother (:class:`~seapath.service.processor.MotionChain`: real-time heave, surge/sway,
delayed heave, monitoring points) and the formatting of the solution CSV feed
nothing back, so they can run one block behind in a second process: the main
process parses, runs the MRU core, the navigator and the smoother with its
feedback; the worker completes each block and writes it.

Assumptions: the worker sees the processor's segments exactly (the block's
columns plus :class:`~seapath.service.processor.MotionInputs` per segment), so it makes
the same calls with the same arrays as the in-process path and the CSV is the same
bytes (``tests/test_replay_pipeline.py``).

Protocol: two one-way pipes. Main to worker: per block one pickled
``(SolutionBlock, [MotionInputs])`` (about 200 kB for 1000 epochs), then ``None``.
The pipe is enlarged to ``PIPE_BYTES`` where the kernel allows it; a full pipe
blocks the sender, which bounds the blocks in flight (back-pressure). Worker to
main: ``("done", rows)`` at the end, or ``("error", text)`` (the exception, then its traceback) before it exits
with status 1. Every write checks for an error first, a dead worker breaks the pipe,
and either raises :class:`PipelineError` in the main process.
"""
from __future__ import annotations

import logging
import multiprocessing as mp
import signal
import traceback
from pathlib import Path
from typing import Any

from seapath import config as config_mod
from seapath.errors import SeapathError
from seapath.outputs.solution import SolutionWriter
from seapath.service.lifeline import exit_with_parent
from seapath.service.processor import MotionChain, MotionInputs, SolutionBlock

log = logging.getLogger(__name__)
PIPE_BYTES = 1 << 20          # about five blocks of 1000 epochs in flight (Linux default max pipe size)
JOIN_TIMEOUT_S = 30.0


class PipelineError(SeapathError):
    """The solution worker failed: carries its traceback (or its exit status)."""


def _serve(data: Any, status: Any, others: tuple, cfg: config_mod.Config, path: str) -> None:
    """The worker: complete and write blocks until ``None``; report the rows or the error."""
    exit_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the main process decides (Ctrl-C ends it)
    for conn in others:                               # inherited ends of the main process (fork)
        conn.close()
    try:
        chain = MotionChain(cfg)
        with SolutionWriter(path) as out:
            while (msg := data.recv()) is not None:
                block, segments = msg
                chain.complete(block, segments)
                out.write(block)
        status.send(("done", out.rows))
    except BaseException as e:                        # noqa: BLE001  (reported, then exit 1)
        try:
            status.send(("error", f"{type(e).__name__}: {e}\n{traceback.format_exc()}"))
        except OSError:                               # the main process is gone: nobody to tell
            pass
        raise SystemExit(1)


def _enlarge(conn: Any) -> None:
    try:
        import fcntl
        fcntl.fcntl(conn.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
    except (ImportError, AttributeError, OSError) as e:   # not Linux, or above pipe-max-size
        log.debug("solution pipe keeps its default size (%s)", e)


class SolutionStage:
    """The main process's end: :meth:`write` a block and its segments; :meth:`close` waits for the rows.

    A context manager: leaving it with an exception stops the worker; :meth:`close`
    must be called on success (it raises :class:`PipelineError` if the worker failed).
    """

    def __init__(self, cfg: config_mod.Config, path: str | Path) -> None:
        self.path = Path(path)
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("fork" if "fork" in methods else "spawn")
        data_r, self._data = ctx.Pipe(duplex=False)
        self._status, status_w = ctx.Pipe(duplex=False)
        _enlarge(self._data)
        others = (self._data, self._status) if ctx.get_start_method() == "fork" else ()
        self._proc = ctx.Process(target=_serve, args=(data_r, status_w, others, cfg, str(self.path)),
                                 name="seapath-solution", daemon=True)
        self._proc.start()
        data_r.close()
        status_w.close()
        self.rows = 0
        self._closed = False

    def write(self, block: SolutionBlock, segments: list[MotionInputs]) -> None:
        """Hand a block (``heave``, ``heave_rate``, ``motion`` still to be done) to the worker."""
        self._check(0.0)
        self._send((block, segments))

    def close(self) -> int:
        """Wait until the worker has written everything; returns the row count."""
        if self._closed:
            return self.rows
        self._send(None)
        self._data.close()
        kind, value = self._reply()
        self._proc.join(JOIN_TIMEOUT_S)
        self._closed = True
        self._status.close()
        if kind != "done":
            raise PipelineError(f"solution worker ({self.path}): expected its row count, found {kind}: {value}")
        self.rows = int(value)
        return self.rows

    def abort(self) -> None:
        """Stop the worker now (the file is left incomplete)."""
        if self._closed:
            return
        self._closed = True
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join(JOIN_TIMEOUT_S)
        self._data.close()
        self._status.close()

    def __enter__(self) -> "SolutionStage":
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is not None:
            self.abort()

    # ---------------------------------------------------------------- internals
    def _send(self, msg: Any) -> None:
        try:
            self._data.send(msg)
        except (BrokenPipeError, ConnectionResetError):
            self._check(5.0)
            self._fail(f"the worker ended (exit status {self._proc.exitcode}) without a message")

    def _check(self, timeout_s: float) -> None:
        """Raise the worker's error if it has sent one (waiting up to ``timeout_s``)."""
        if self._status.poll(timeout_s):
            kind, value = self._reply()
            self._fail(value if kind == "error" else f"unexpected {kind!r} before the end: {value}")

    def _reply(self) -> tuple[str, Any]:
        while not self._status.poll(1.0):
            if not self._proc.is_alive() and not self._status.poll(0.1):
                return "exit", f"the worker ended (exit status {self._proc.exitcode}) without a message"
        try:
            return self._status.recv()
        except (EOFError, OSError):
            self._proc.join(JOIN_TIMEOUT_S)
            return "exit", f"the worker ended (exit status {self._proc.exitcode}) without a message"

    def _fail(self, detail: str) -> None:
        self.abort()
        raise PipelineError(f"solution worker ({self.path}) failed: {detail.rstrip()}")
