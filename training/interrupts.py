"""Ctrl-C (SIGINT) around the training's critical sections: held back while the checkpoint is
written and the workers shut down (``ctrl_c_held``), ignored while worker processes start
(``ctrl_c_ignored``)."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading


@contextlib.contextmanager
def ctrl_c_held(note: str):
    """Hold Ctrl-C (SIGINT) back while the block runs (the checkpoint is written, the workers
    shut down): a Ctrl-C meanwhile prints ``note``, and KeyboardInterrupt is raised when the
    block is done. Outside the main thread, inside another such block or with SIGINT ignored
    the block runs as it is."""
    current = signal.getsignal(signal.SIGINT)
    if (threading.current_thread() is not threading.main_thread() or current is signal.SIG_IGN
            or getattr(current, "holds_ctrl_c", False)):
        yield
        return
    caught = []

    def hold(signum, frame):
        caught.append(signum)
        print(note, file=sys.stderr, flush=True)

    hold.holds_ctrl_c = True
    signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, current if current is not None else signal.default_int_handler)
    if caught:
        raise KeyboardInterrupt


@contextlib.contextmanager
def ctrl_c_ignored():
    """Ignore Ctrl-C (SIGINT) while the block runs. Processes started in it inherit that: a
    Ctrl-C at the terminal (sent to the whole process group) then reaches this process only,
    which stops them, instead of interrupting them with tracebacks of their own (worker
    processes import torch for seconds before TorchRL catches it). Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    current = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, current if current is not None else signal.default_int_handler)
