"""Library thread pools held to one thread while `reconstruct` runs its own threads.

`reconstruct` already keeps the cores busy with its own threads (features, regression) and
ffmpeg's; OpenBLAS's and OpenCV's pools on top of that only spin and switch (measured at
1440x1080 from masks on the 2-core machine: 25.7-31.6 ms CPU per frame with OpenBLAS at one
thread against 31.4-37.1 ms with its default, alternating runs).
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
def single_threaded_libraries() -> Iterator[None]:
    """OpenBLAS (when found) and OpenCV at one thread each inside; as they were after."""
    blas = _openblas()
    blas_threads = blas[0]() if blas else None
    cv_threads = cv2.getNumThreads()
    try:
        if blas:
            blas[1](1)
        cv2.setNumThreads(1)
        yield
    finally:
        if blas and blas_threads:
            blas[1](blas_threads)
        cv2.setNumThreads(cv_threads)
