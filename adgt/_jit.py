"""The compiled kernels, or the same source run as Python for small games.

Loading numba and its cached kernels costs a process about 0.8 s before the first compiled
call (numba's import and the initialisation of its target context, then about 30 ms per
kernel), which is far more than a game of a few dozen states needs. Every kernel module
(``adgt._certify_kernels``, ``adgt._evaluation_kernels``, ``adgt._state_space_kernels``,
``adgt.matrix_games._kernels``) is written in the subset of Python that numba compiles, with
no fast-math, so run as Python it computes the same IEEE-754 doubles operation for operation.
:func:`kernels` hands out either the compiled module (the ordinary import, numba's disk
cache) or a second copy of the same file executed without numba (:func:`njit_for` makes
``@njit`` the identity there); which one depends only on :func:`interpreted`, and both give
the same bits (the tests compare them), so the choice is about time alone.

The choice (:func:`interpreted`): Python while the process has not loaded numba and the
work of the region (``work``, a size such as states times joint actions) is at most
:data:`PYTHON_WORK`, and only until the regions run as Python have spent
:data:`PYTHON_BUDGET_S` seconds in all; from then on numba (a process that solves many small
games pays the compiled kernels' load once, and never more than about twice what it would
have paid with numba from the start).
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import sys
import threading
import time
import types
from collections.abc import Callable, Iterator
from typing import Any

__all__ = ["PYTHON_WORK", "PYTHON_BUDGET_S", "njit_for", "kernels", "interpreted",
           "interpreting", "python_kernels"]

#: Largest region run as Python, in stage-game entries of one sweep
#: (:func:`adgt.shapley.kernel_work`). As Python a solve costs about 10-20 times the compiled
#: one's warm time: measured on a loaded 2-core machine, 0.09-0.11 s for the 336-state
#: bridge-and-road game (6480 entries; compiled 0.011 s warm, but about 0.9 s for the first
#: solve of a process), 0.10 s for a 189-state paper game (3078), 0.12 s for coordination
#: (840 entries, 112 states); ten-nodes (1.2e6) takes 24 s as Python. Near this size the two
#: meet: a fresh process solves ``random_model(20, seed=0)`` (420 states, 11718 entries) in
#: 0.79-0.85 s as Python and 0.69-0.82 s with numba's cached kernels, and larger games
#: (27090, 49455 entries) take 1.2-1.4 s as Python against 0.5-0.75 s with numba.
PYTHON_WORK = 10_000
#: Seconds the regions run as Python may spend in a process before numba takes over.
PYTHON_BUDGET_S = 0.8

_SUFFIX = "__python"  # the module name of a kernel file's Python copy
_lock = threading.Lock()
_depth = 0  # regions run as Python, entered and not left (threads of one solve included)
_spent = 0.0


def njit_for(module: str) -> Callable[..., Any]:
    """``numba.njit`` for a kernel module, or the identity decorator for its Python copy."""
    if module.endswith(_SUFFIX):
        def identity(*args: Any, **_options: Any) -> Any:
            if len(args) == 1 and callable(args[0]):  # @njit
                return args[0]
            return lambda func: func  # @njit(...)

        return identity
    from numba import njit

    return njit


def _python_copy(name: str) -> types.ModuleType:
    """The kernel module ``name`` executed again as Python, under ``name + __python``."""
    copy = name + _SUFFIX
    mod = sys.modules.get(copy)
    if mod is None:
        with _lock:
            mod = sys.modules.get(copy)
            if mod is None:
                origin = importlib.util.find_spec(name).origin
                spec = importlib.util.spec_from_file_location(copy, origin)
                mod = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(mod)
                sys.modules[copy] = mod
    return mod


def interpreting() -> bool:
    """Whether kernels now run as Python (inside an :func:`interpreted` region)."""
    return _depth > 0


def kernels(name: str) -> types.ModuleType:
    """The kernel module ``name`` (e.g. ``"adgt._certify_kernels"``): its Python copy inside
    an :func:`interpreted` region, else the compiled one."""
    return _python_copy(name) if _depth > 0 else importlib.import_module(name)


@contextlib.contextmanager
def interpreted(work: int) -> Iterator[bool]:
    """Run the kernels of this region as Python when it is small (see the module notes).

    Yields whether it does. Nested regions follow the outermost one.
    """
    with _lock:
        python = _depth > 0 or ("numba" not in sys.modules and work <= PYTHON_WORK
                                and _spent < PYTHON_BUDGET_S)
    if not python:
        yield False
        return
    with python_kernels():
        yield True


@contextlib.contextmanager
def python_kernels() -> Iterator[None]:
    """Run every kernel as Python inside this region, whatever its size (the tests compare
    the two paths with it); its time counts towards :data:`PYTHON_BUDGET_S`."""
    global _depth, _spent
    with _lock:
        _depth += 1
    t0 = time.perf_counter()
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _spent += time.perf_counter() - t0
