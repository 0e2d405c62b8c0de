"""One BLAS thread for the live estimator's small linear algebra.

The live path already splits its two cores by task (the network on one, SGBM on a second
thread), and its own linear algebra is small: 3 × 3 and 6 × 6 inverses and least squares in
the key points' geometry, a few thousand points in ICP. OpenBLAS hands even those to its
second thread, which then waits for a core the other task holds: a 6 × 6 inverse that takes
12 µs alone took about 1 ms a call inside the estimator (cProfile, 300 pairs), and the
geometry's p95 fell from 11 to 5 ms with one thread (docs/keypoints.md, "Camera rate").
"""

from __future__ import annotations

from contextlib import AbstractContextManager

_controller = None


def one_blas_thread() -> AbstractContextManager:
    """A context in which BLAS runs on one thread, restored on leaving (15 µs a use; the
    libraries are looked up on the first)."""
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")
