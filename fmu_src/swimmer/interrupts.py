"""SIGINT and SIGTERM as an exception the commands can act on, and sections they cannot cut in half.

``handled()`` (in the main thread) makes both signals raise ``Interrupted`` (a
``KeyboardInterrupt`` that knows its signal), so that a command can write what it has and exit
with ``128 + signum``. Inside ``held()`` the exception waits until the section is over: a chunk of
output is written whole or not at all. (Blocking the signals instead would not do: the kernel
hands a blocked signal to another thread, and Python then runs the handler in the main thread
anyway.)
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; ``signum`` says which, ``name`` its name (``"SIGINT"``)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


class _State:
    depth = 0  #: ``held`` sections open
    pending: int | None = None  #: a signal that arrived inside one


def _arrived(signum, frame) -> None:
    if _State.depth:
        _State.pending = _State.pending or signum
        return
    raise Interrupted(signum)


@contextmanager
def held() -> Iterator[None]:
    """Hold ``Interrupted`` back meanwhile; it is raised when the outermost section ends."""
    _State.depth += 1
    try:
        yield
    finally:
        _State.depth -= 1
        if not _State.depth and _State.pending is not None:
            signum, _State.pending = _State.pending, None
            raise Interrupted(signum)


@contextmanager
def handled() -> Iterator[None]:
    """Make SIGINT and SIGTERM raise ``Interrupted`` meanwhile (in the main thread; elsewhere, where
    Python allows no handlers, nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _arrived) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
