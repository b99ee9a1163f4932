"""The BLAS thread count a process really runs with (no side effects on import: the
subprocesses of tests/test_packaging.py import it before numpy)."""

from __future__ import annotations

from pathlib import Path


def openblas_threads() -> int | None:
    """The number of threads numpy's OpenBLAS runs with, from OpenBLAS itself (the bundled
    library's ``openblas_get_num_threads``); None when numpy's BLAS is not such an OpenBLAS."""
    import ctypes
    import glob

    import numpy as np

    for lib in glob.glob(str(Path(np.__file__).parent.parent / "numpy.libs" / "*openblas*.so*")):
        handle = ctypes.CDLL(lib)
        for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_",
                     "openblas_get_num_threads"):
            if hasattr(handle, name):
                return int(getattr(handle, name)())
    return None
