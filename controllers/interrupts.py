"""Ctrl-C during compiled work: a CasADi NLP solve, a compiled closed loop.

CasADi's IPOPT interface polls Python's signals during a solve; a KeyboardInterrupt raised there is
caught inside CasADi, which prints a ``KeyboardInterruptException`` warning and ends the solve with the
status ``NonIpopt_Exception_Thrown``. The NMPC then counts a failed solve, applies its fallback and the
run goes on: the user's Ctrl-C is lost and the sample it hit is spoiled. :func:`delivered_after` wraps a
solve so that an interrupt that arrives during it still stops the solve early (as before) and is then
delivered again, to the handler that was in place, once the solver has returned.

A compiled closed loop (numba, :mod:`workbench.sim.compiled_loop`) does not look at signals: an interrupt that
arrives during it takes effect when the whole run has been computed, and raised then it would throw that run
away. :func:`noted_during` notes it instead, so that the caller keeps the run and then stops.

Reading CasADi's results into numpy (a ``DM`` through its ``__array__``, a solver's ``stats()``) calls into
CasADi's bindings; an interrupt whose handler runs inside such a call surfaced once as ``SystemError: <function
DM.__array__> returned a result with an exception set`` (a converged-scheme run in fresh-clone CI), not as the
KeyboardInterrupt the loop stops on. :func:`deferred` holds it until the stretch of such calls has ended.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["delivered_after", "noted_during", "deferred"]


@contextmanager
def delivered_after():
    """Around a CasADi solve: a SIGINT received inside is re-raised (``signal.raise_signal``) after it, to the
    SIGINT handler that was installed before, so that Python's default handler raises KeyboardInterrupt in the
    caller's code. Off the main thread (where Python delivers no signals), or with SIGINT ignored or handled
    outside Python, nothing changes."""
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield
        return
    received = []

    def record(signum, frame):
        received.append(signum)
        if previous is signal.default_int_handler:
            raise KeyboardInterrupt  # the solver stops at its next poll, as it would have without the wrapper

    signal.signal(signal.SIGINT, record)
    try:
        yield
    except KeyboardInterrupt:  # raised outside the solver's own catch: the caller has it already
        received.clear()
        raise
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            signal.raise_signal(signal.SIGINT)


@contextmanager
def noted_during():
    """Around compiled code that runs to its end whatever the signals: yields a list to which a SIGINT received
    inside is appended instead of raising KeyboardInterrupt, so that the caller can keep what the block computed
    and then stop (the handler that was installed before is put back after the block). Off the main thread, or
    with SIGINT ignored or handled outside Python, nothing is noted and nothing changes."""
    previous = signal.getsignal(signal.SIGINT)
    received: list = []
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield received
        return
    signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield received
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def deferred():
    """Around a short stretch of calls into CasADi's bindings (its results read into numpy): a SIGINT received
    inside raises KeyboardInterrupt once the stretch has ended, in Python's own code, not inside one of those
    calls (and instead of an error the stretch raised meanwhile). Off the main thread, or with SIGINT ignored or
    handled outside Python, nothing changes."""
    with noted_during() as received:
        try:
            yield
        except Exception:
            if received:
                raise KeyboardInterrupt from None
            raise
    if received:
        raise KeyboardInterrupt
