"""The ``progress=`` keyword of the long calls (``grid``, ``sweep``, ``design_schedule``, the study,
``robustness.montecarlo``), with one meaning everywhere:

* ``None`` (the default) or ``True``: a tqdm bar on stderr when tqdm is installed (the ``tqdm`` extra),
  nothing when it is not;
* ``False``: nothing, and the call runs as it would without the keyword;
* a callable: called as ``progress(done, total)`` after each part of the work, ``done`` rising to
  ``total`` (its last call is ``progress(total, total)`` when the call succeeds).

Anything else is refused with a TypeError before any work starts.
"""

from __future__ import annotations

from typing import Callable, Tuple, Union

__all__ = ["Progress", "check_progress", "progress_bar", "tqdm_available", "wants_parts"]

#: The type of the keyword.
Progress = Union[None, bool, Callable[[int, int], None]]

#: Seconds a tqdm bar waits before it appears, so that a call that ends sooner shows none.
BAR_DELAY = 0.5


def check_progress(progress) -> None:
    """TypeError unless ``progress`` is None, a bool or a callable."""
    if not (progress is None or isinstance(progress, bool) or callable(progress)):
        raise TypeError(f"progress must be None, a bool or a callable, got {type(progress).__name__}")


def _tqdm():
    """tqdm's class, or None when tqdm is not installed."""
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm


def tqdm_available() -> bool:
    """Whether a tqdm bar can be shown."""
    return _tqdm() is not None


def wants_parts(progress, large: bool) -> bool:
    """Whether a call should run in parts to report its progress: always for a callable, for a bar
    (``None``/``True``) only when tqdm is installed and the call is ``large``, never for ``False``."""
    if callable(progress):
        return True
    if progress is False:
        return False
    return large and tqdm_available()


def progress_bar(progress, total: int, desc: str, unit: str = "it") -> Tuple[Callable[[int], None], Callable[[], None],
                                                                              Callable[[str], None]]:
    """``(update(k), close(), describe(text))`` for the keyword's value: ``update(k)`` adds ``k`` to
    the work done and reports it, ``describe`` names the part now running (shown by a bar, ignored by a
    callable). A callable is called with the running total; a bar (when tqdm is installed) is
    ``desc`` with ``unit``; otherwise all three do nothing."""
    def nothing(*_a):
        return None

    if callable(progress):
        state = {"done": 0}

        def upd(k: int) -> None:
            state["done"] += k
            progress(state["done"], total)

        return upd, nothing, nothing
    tqdm = None if progress is False else _tqdm()
    if tqdm is None:
        return nothing, nothing, nothing
    bar = tqdm(total=total, unit=unit, desc=desc, leave=False, delay=BAR_DELAY)
    return bar.update, bar.close, bar.set_description_str
