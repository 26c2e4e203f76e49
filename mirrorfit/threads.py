"""Library thread pools (OpenBLAS, OpenCV) held to a few threads while a stage runs its own.

`reconstruct` and `segment` already keep the cores busy with their own threads and ffmpeg's;
the libraries' pools on top of that only spin and switch (measured at 1440x1080 from masks on
the 2-core machine: reconstruct 25.7-31.6 ms CPU per frame with OpenBLAS at one thread against
31.4-37.1 ms with its default, alternating runs).
"""

import ctypes
import glob
import os
from collections.abc import Iterator
from contextlib import contextmanager

import cv2
import numpy as np


def _openblas() -> tuple[object, object] | None:
    """numpy's bundled OpenBLAS (get, set) thread-count functions, or None where absent."""
    folder = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    for path in glob.glob(os.path.join(folder, "libscipy_openblas*.so")):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in (
            ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
            ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
            ("openblas_get_num_threads", "openblas_set_num_threads"),
        ):
            get, put = getattr(lib, get_name, None), getattr(lib, set_name, None)
            if get is not None and put is not None:
                get.restype = ctypes.c_int
                put.argtypes = [ctypes.c_int]
                return get, put
    return None


@contextmanager
def library_threads(*, opencv: int | None = None, blas: int | None = None) -> Iterator[None]:
    """OpenCV and OpenBLAS (when found) at the given thread counts inside (None: left as
    they are); as they were after."""
    pool = _openblas() if blas else None
    blas_before = pool[0]() if pool else None
    cv_before = cv2.getNumThreads()
    try:
        if pool:
            pool[1](blas)
        if opencv:
            cv2.setNumThreads(opencv)
        yield
    finally:
        if pool and blas_before:
            pool[1](blas_before)
        cv2.setNumThreads(cv_before)
