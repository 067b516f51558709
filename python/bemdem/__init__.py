"""bemdem: 2D BEM-DEM coupling for dynamic problems in rock and soil (Barros et al. 2023).

The same Rust code as the ``dem-runner`` and ``bem-assembler`` binaries, driven from Python:

>>> import bemdem
>>> case = bemdem.Case.load("data/cases/rod-dem.toml")
>>> case.set("contact.f_e", 80.0)
>>> result = bemdem.run(case)
>>> result.probes["tip.ux"][-1], result.errors["tip.ux"].rms

Coupled and BEM-only cases run on operators built once (``build_operators``) and reused for
many runs. Errors are exceptions: ``CaseError`` (with ``file``, ``key``, ``problem``),
``OperatorError``, ``RunError``, ``ServiceError``, all ``BemdemError``.
"""

from __future__ import annotations

import os
from typing import Callable, Mapping, Optional, Union

from . import _native
from ._native import (
    BemdemError,
    Case,
    CaseError,
    Client,
    OperatorError,
    Operators,
    RunError,
    ServiceError,
)
from ._result import Frames, ProbeError, Result

__version__: str = _native.__version__

__all__ = [
    "BemdemError",
    "Case",
    "CaseError",
    "Client",
    "Frames",
    "OperatorError",
    "Operators",
    "ProbeError",
    "Result",
    "RunError",
    "ServiceError",
    "build_operators",
    "read_results",
    "run",
]

PathLike = Union[str, "os.PathLike[str]"]
Progress = Callable[[int, int], object]


def _case(case: Union[Case, PathLike], set: Optional[Mapping[str, object]] = None) -> Case:
    if isinstance(case, Case):
        return case.with_values(dict(set)) if set else case
    return Case.load(os.fspath(case), dict(set) if set else None)


def build_operators(
    case: Union[Case, PathLike],
    store: Optional[PathLike] = None,
    path: Optional[PathLike] = None,
    *,
    force: bool = False,
    paper_path: bool = False,
    threads: Optional[int] = None,
    progress: Optional[Progress] = None,
    max_memory: Union[None, int, float, str] = None,
    verbose: bool = False,
) -> Operators:
    """Builds the CQ-BEM operators of a coupled or BEM-only case, as ``bem-assembler build``.

    ``store=DIR`` puts the file at ``DIR/ID.h5`` (ID: the fingerprint of what the operators
    depend on) and reuses it when it is already there, whole and long enough (``force=True``
    rebuilds); ``path=FILE`` writes that file. ``paper_path=True`` also writes the paper's
    G^(k), H^(k) (``run(..., coupling="paper")``). ``progress(done, total)`` sees the contour
    points assembled. The GIL is released while the assembly runs; Ctrl-C takes effect when it
    has finished (nothing half-written is left: files are written through a temporary name).
    """
    return _native.build_operators(
        _case(case),
        store=None if store is None else os.fspath(store),
        path=None if path is None else os.fspath(path),
        force=force,
        paper_path=paper_path,
        threads=threads,
        progress=progress,
        max_memory=max_memory,
        verbose=verbose,
    )


def run(
    case: Union[Case, PathLike],
    operators: Union[None, Operators, PathLike] = None,
    *,
    set: Optional[Mapping[str, object]] = None,
    threads: Optional[int] = None,
    progress: Optional[Progress] = None,
    coupling: str = "fast",
    allow_unstable: bool = False,
    out: Optional[PathLike] = None,
    max_memory: Union[None, int, float, str] = None,
) -> Result:
    """Runs a case (a ``Case`` or a case file) as ``dem-runner run`` does, and returns a ``Result``.

    ``operators``: the operator file of a coupled or BEM-only case (an ``Operators`` or a
    path); when None they are assembled in memory for this run. ``set``: overrides
    (``{"contact.f_e": 80}``) applied to a copy of the case. ``threads``: worker threads (None:
    all cores; results are the same bits for any number). ``progress(step, steps)`` is called a
    few times a second from this thread. ``out``: also write the binary's output folder
    (probes.csv, summary.json, results.h5, frames). The GIL is released while the run steps;
    Ctrl-C stops it cleanly (KeyboardInterrupt, nothing written).
    """
    ops = None if operators is None else os.fspath(operators)
    raw = _native.run(
        _case(case, set),
        operators=ops,
        threads=threads,
        progress=progress,
        coupling=coupling,
        allow_unstable=allow_unstable,
        out=None if out is None else os.fspath(out),
        max_memory=max_memory,
    )
    return Result._from_native(raw)


def read_results(path: PathLike) -> Result:
    """Reads ``results.h5`` written by ``dem-runner run`` or ``run(..., out=DIR)`` (the file, or
    the output folder holding it) into a ``Result``; ``summary`` comes from summary.json beside
    it when it is there."""
    return Result._from_native(_native.read_results(os.fspath(path)))
