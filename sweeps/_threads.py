"""One BLAS thread while a sweep runs in-process, as Dask gives its worker processes.

The planners' linear algebra is small (n <= 7 joints); OpenBLAS's extra
threads only compete for the cores (measured on the project's loaded 2-core
machine: 49 ms per Puma planning case in-process with the default threads,
19 ms with one). ``threadpoolctl`` finds the BLAS libraries numpy and scipy
loaded, whatever their build, and restores their thread counts on exit.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from threadpoolctl import threadpool_limits


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Limit the loaded BLAS libraries to one thread inside the block."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield
