"""Thread discipline of the library's control loops: every BLAS / OpenMP pool at one thread while a loop runs.

A closed loop works on small arrays (joint vectors, a few-thousand-element weight matrix): a thread pool
gains it nothing, and NumPy's OpenBLAS wakes one for operations as small as a dot product of ~26 000
doubles. On a machine doing anything else those threads wait for cores that other processes hold: a
7-DOF adaptive run went from 0.34 ms to 1.5-12 ms per period (docs/performance.md, *Thread pools*).
:func:`single_threaded` limits the pools from inside the process with ``threadpoolctl`` (Dask's nanny
does the same in its workers through the environment; a plain process does not) and gives them back
when the loop ends, so a user's own NumPy work around a simulation keeps its threads.
"""

from __future__ import annotations

from typing import Any

_CONTROLLER: Any = None


def single_threaded() -> Any:
    """Set every BLAS / OpenMP thread pool of the process to one thread, until the returned limiter's
    ``restore_original_limits()`` (or the end of its ``with`` block).

    The pools are found once per process (``threadpoolctl.ThreadpoolController``: a scan of the loaded
    libraries, about 10 ms) and limited on each call (about 30 us), so a loop pays this once, not per
    period. The limit is process-wide: loops run in several Python threads at once share it.
    """
    global _CONTROLLER
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1)
