"""The garbage collector around a control loop: :func:`collector_off`."""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator


@contextlib.contextmanager
def collector_off(collect_first: bool = False) -> Iterator[None]:
    """The heap as it stands (imports, solvers loaded, the loop's set-up) frozen out of the
    garbage collector and the collector off inside, as a real-time loop runs once set up: a
    collection would land inside whichever step reaches its threshold (0.1-1.5 ms, a warm
    solve's time 5-50x over), and reference counting still frees every plan. ``collect_first``:
    collect before freezing (a process that runs several loops frees the earlier ones' objects).
    On again, and unfrozen, after."""
    if collect_first:
        gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()
