"""What every checker does first with a student's answer: accept a value or a function, and report a blank
one -- nbgrader's stub ``raise NotImplementedError()`` under ``# YOUR CODE HERE`` (what ``make student``
leaves in place of each solution), or ``None`` -- as not written yet, naming what to write."""
from __future__ import annotations

BLANK = ("is not written yet: replace `raise NotImplementedError()` under `# YOUR CODE HERE` with your code "
         "(the markdown above the cell says what it should compute)")


def call(fn, *args, what: str | None = None, allow_none: bool = False):
    """``fn(*args)``; a stub that raises NotImplementedError becomes a message that teaches. ``None`` is
    refused as a forgotten ``return`` unless ``allow_none`` (an answer that may be "no value")."""
    name = what or getattr(fn, "__name__", "your function")
    try:
        out = fn(*args)
    except NotImplementedError:
        raise AssertionError(f"{name} {BLANK}") from None
    if out is None and not allow_none:
        raise AssertionError(f"{name} returned None: end it with `return` and your result")
    return out


def resolve(answer, *args, what: str = "your answer"):
    """The answer itself: a value, or a function called with ``args`` (see :func:`call`)."""
    if callable(answer):
        return call(answer, *args, what=getattr(answer, "__name__", what))
    if answer is None:
        raise AssertionError(f"{what} is None: compute it in the cell above")
    return answer
