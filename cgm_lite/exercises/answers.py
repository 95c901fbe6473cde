"""What every checker does with a student's answer: accept a value or a function, report a blank one --
nbgrader's stub ``raise NotImplementedError()`` under ``# YOUR CODE HERE`` (what ``make student`` leaves in
place of each solution), or ``None`` -- as not written yet, compare it with the library's answer and name
the likely mistake it matches, and give the verdict as one line (:func:`checker`)."""
from __future__ import annotations

import functools
import sys

import numpy as np
import torch

from cgm_lite.utils import error_line

BLANK = ("is not written yet: replace `raise NotImplementedError()` under `# YOUR CODE HERE` with your code "
         "(the markdown above the cell says what it should compute)")


def checker(check):
    """A notebook's checker: a right answer prints "Correct: ..." (stdout); a wrong or missing one prints
    one line, "✗ <what is wrong>", on stderr, with no traceback, and the notebook goes on (Run All runs to
    the end; the cells after an exercise use the library's version). nbgrader's autograde gives a test
    cell with stderr output no points. ``check.strict(...)`` raises the AssertionError instead (tests)."""
    @functools.wraps(check)
    def run(*args, **kwargs):
        try:
            return check(*args, **kwargs)
        except AssertionError as e:
            print(f"✗ {e}", file=sys.stderr, flush=True)
            return None
    run.strict = check
    return run


def call(fn, *args, what: str | None = None, allow_none: bool = False):
    """``fn(*args)``; a stub that raises NotImplementedError becomes a message that teaches. ``None`` is
    refused as a forgotten ``return`` unless ``allow_none`` (an answer that may be "no value"). Any other
    exception is reported as the answer's own error, in one line."""
    name = what or getattr(fn, "__name__", "your function")
    try:
        out = fn(*args)
    except NotImplementedError:
        raise AssertionError(f"{name} {BLANK}") from None
    except AssertionError:
        raise
    except Exception as e:  # noqa: BLE001 - a student's code can fail in any way: say how, in one line
        raise AssertionError(f"{name} raised {type(e).__name__}: {error_line(e)}") from None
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


def as_array(x) -> np.ndarray:
    """A torch tensor (detached) or anything array-like as a float64 numpy array."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def close(a, b, atol: float = 1e-5, rtol: float = 1e-4) -> bool:
    """Whether two arrays (or tensors) have the same shape and values within tolerance."""
    a, b = as_array(a), as_array(b)
    return a.shape == b.shape and bool(np.allclose(a, b, atol=atol, rtol=rtol))


def compare(got, want, case: str, mistakes=(), atol: float = 1e-5, rtol: float = 1e-4) -> None:
    """Raise AssertionError unless ``got`` equals the library's ``want`` (shape and values). ``mistakes``:
    (wrong output, hint) pairs, the outputs of the likely mistakes on the same inputs: the first one that
    ``got`` matches is named. ``case``: the inputs, in words ("a batch (2, 5, 3) with a timeout")."""
    g, w = as_array(got), as_array(want)
    if g.shape != w.shape:
        raise AssertionError(f"for {case} the result must have shape {tuple(w.shape)}, yours has {tuple(g.shape)}")
    if np.allclose(g, w, atol=atol, rtol=rtol):
        return
    for wrong, hint in mistakes:
        if close(g, wrong, atol, rtol):
            raise AssertionError(f"for {case}: {hint}")
    i = np.unravel_index(int(np.argmax(np.abs(g - w))), w.shape) if w.shape else ()
    where = f" at index {tuple(int(k) for k in i)}" if w.shape else ""
    raise AssertionError(f"for {case} the library gives {float(w[i]):.6g}{where}, yours {float(g[i]):.6g} "
                         f"(max |difference| {float(np.max(np.abs(g - w))):.3g})")
