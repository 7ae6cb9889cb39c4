"""The warnings a study's case raises, kept with the case instead of printed by whichever process ran it.

A case's warnings (a ROM whose steady gains miss its plant's, an NMPC that predicts with a poor model, a coarse
wave grid) are properties of that case: :func:`recording` collects them while it runs, the runner stores them
in its ``metrics.json``, the report lists them, and the run re-issues each distinct one once at its end as a
:class:`CaseWarning` naming how many cases raised it. Printed where they were raised, they would go to a Dask
worker's log, or come once per worker process under the progress bar, not once per case.

:func:`recording` is safe across threads (a Dask worker runs cases on several): the hook it puts in
``warnings.showwarning`` is installed by the first recording and removed by the last, and routes each
warning to the innermost recording of the thread that raised it (warnings of other threads are shown as
before). Filters keep their meaning (an ignored warning stays ignored, an error raises); only Python's
"once per place" memory is reset when a recording starts, so that each case records what it raised.
"""

from __future__ import annotations

import threading
import warnings
from contextlib import contextmanager

from plants.validation import AfterRunWarning

__all__ = ["recording", "recorded", "reissue", "CaseWarning", "MAX_REISSUED"]

#: Most distinct warnings a run re-issues (the others are counted in one more line; the report lists them all).
MAX_REISSUED = 10

_local = threading.local()
_lock = threading.Lock()
_installed = {"users": 0, "shown_by": None}


class CaseWarning(AfterRunWarning):
    """A warning raised by some of a study's cases, re-issued once after the run with how many raised it."""


def recorded(caught: list) -> list[dict]:
    """A :func:`recording`'s warnings as a case's ``metrics.json`` keeps them: ``{"category", "message"}``."""
    return [{"category": category.__name__, "message": message} for category, message in caught]


def reissue(study: str, raised: dict[str, int], cases: int) -> None:
    """Re-issue, once each, the distinct warnings of a study's ``cases``: ``raised`` maps each warning's message
    to how many cases raised it (the first :data:`MAX_REISSUED`, then one line counting the rest)."""
    listed = list(raised.items())
    for message, count in listed[:MAX_REISSUED]:
        warnings.warn(f"{count} of {cases} cases of {study!r}: {message}", CaseWarning, stacklevel=3)
    if len(listed) > MAX_REISSUED:
        rest = listed[MAX_REISSUED:]
        warnings.warn(f"{len(rest)} more distinct warnings in the cases of {study!r} (raised {sum(c for _, c in rest)} "
                      "times): its report's Warnings section lists them all", CaseWarning, stacklevel=3)


def _show(message, category, filename, lineno, file=None, line=None) -> None:
    stack = getattr(_local, "stack", None)
    if stack:
        stack[-1].append((category, str(message)))
    else:
        _installed["shown_by"](message, category, filename, lineno, file, line)


@contextmanager
def recording():
    """Collect, in this thread, the warnings raised in the block instead of showing them: yields a list that
    receives each distinct one once as a ``(category, message)`` pair, in the order first raised. Nestable
    (the innermost recording gets them)."""
    with _lock:
        if _installed["users"] == 0:
            _installed["shown_by"] = warnings.showwarning
            warnings.showwarning = _show
        _installed["users"] += 1
    # A catch-all "default" filter, as Python's own default action: the filters mean what they meant, and adding
    # it (once; later calls only re-add it last) starts their "once per place" memory afresh.
    warnings.simplefilter("default", append=True)
    caught: list = []
    stack = _local.__dict__.setdefault("stack", [])
    stack.append(caught)
    try:
        yield caught
    finally:
        stack.pop()
        with _lock:
            _installed["users"] -= 1
            if _installed["users"] == 0:
                warnings.showwarning = _installed["shown_by"]
        unique = list(dict.fromkeys(caught))
        caught[:] = unique
