"""Single-threaded BLAS for vivride's processes, chosen by their entry points, not by importing.

The numerics work on small matrices (a few sensors x a few thousand samples) many times a
second; a multi-threaded BLAS only adds thread hand-offs there, and on a loaded 2-core machine
they cost 10-80 ms per estimator update instead of about 1.5 ms (bench/bench_replay.py). The
``vivride`` command line (:func:`vivride_ros.cli.main`), the test suite's conftest and the
bench scripts therefore ask for one BLAS thread, in their environment, so the processes they
start inherit it: the catalogue's local Dask workers do (Dask's nanny keeps a value set in the
environment, and its own default is one thread too). Importing :mod:`vivride_ros` changes
nothing: a program that uses the library keeps its own choice.

OpenBLAS, OpenMP and MKL read these variables once, when they are loaded (with numpy), so
:func:`single_thread_blas` must run before numpy is first imported.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, MutableMapping

#: The variables the BLAS builds numpy may load read for their thread count.
BLAS_THREAD_VARIABLES: tuple[str, ...] = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                          "MKL_NUM_THREADS")


def single_thread_environment(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The thread variables as :func:`single_thread_blas` leaves them: the value in ``environ``
    (default ``os.environ``) where the user set one, else ``"1"``."""
    env = os.environ if environ is None else environ
    return {name: env.get(name, "1") for name in BLAS_THREAD_VARIABLES}


def single_thread_blas(environ: MutableMapping[str, str] | None = None) -> bool:
    """Ask for one BLAS thread in ``environ`` (default ``os.environ``, so also for the
    processes this one starts), keeping any variable the user set explicitly.

    Returns False when numpy is already imported in this process: its BLAS has sized its
    thread pool, and the setting only reaches child processes.
    """
    env = os.environ if environ is None else environ
    env.update(single_thread_environment(env))
    return "numpy" not in sys.modules
