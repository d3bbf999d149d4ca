"""The generated kernels of a mechanism: cached on disk, evaluated for one state or a batch.

:func:`load_kernels` returns the kernels of a description, deriving them
(:func:`rpr_mechanism.derivation.kernel_source`) only when the cache holds none for its content
(the SHA-256 of robot.urdf and robot.yaml) and this engine version.  The cache is a directory of
Python files, ``$RPR_CACHE_DIR`` or ``$XDG_CACHE_HOME/rpr_singularity_control/mechanisms``
(default ``~/.cache/...``); a file that does not carry its key in its first line, or does not
run, is derived again rather than trusted.  A file is written to a temporary name and renamed,
so concurrent tools never read half of one.

:class:`Kernels` evaluates a kernel with the components of its vectors: for one state (vectors
of shape (m,)) as Python floats with :mod:`math` -- several times faster than numpy on scalars
-- and for a batch (..., m) as arrays with numpy; the result is an array of the kernel's shape
with the batch's leading axes.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from rpr_mechanism.planar import PlanarTree

KERNEL_NAMES = (
    "closure",
    "task",
    "gamma",
    "gamma_dot",
    "gamma_ddot_qd",
    "mass",
    "mass_dot",
    "bias",
    "bias_dot",
    "potential",
    "frame_positions",
)
"""The generated kernels (:data:`rpr_mechanism.derivation.KERNELS` gives their arguments)."""

__all__ = ["ENGINE_VERSION", "KERNEL_NAMES", "Kernels", "cache_directory", "load_kernels"]

ENGINE_VERSION = "1"
"""The derivation's version: part of every cache key, raised when the generated code changes."""

_MATH = SimpleNamespace(cos=math.cos, sin=math.sin)
_NUMPY = SimpleNamespace(cos=np.cos, sin=np.sin)


def cache_directory() -> Path:
    """Where derived kernels are kept (see the module docstring)."""
    if os.environ.get("RPR_CACHE_DIR"):
        return Path(os.environ["RPR_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "rpr_singularity_control" / "mechanisms"


class Kernels:
    """The kernels of one mechanism (``functions``: name -> generated function).

    ``shapes`` gives each kernel's output shape; :meth:`evaluate` calls one.
    """

    def __init__(self, functions: dict[str, object], shapes: dict[str, tuple[int, ...]]) -> None:
        self.functions = functions
        self.shapes = shapes

    def evaluate(self, name: str, *vectors: np.ndarray) -> np.ndarray:
        """The kernel ``name`` at the given vectors (each (m,) or (..., m), ``par`` last).

        One state when the first vector is one-dimensional (and the others too); otherwise a
        batch with the first vector's leading axes (the others broadcast against it).
        """
        function, shape = self.functions[name], self.shapes[name]
        if vectors[0].ndim == 1 and all(v.ndim == 1 for v in vectors):
            values = function(*(v.tolist() for v in vectors), _MATH.cos, _MATH.sin)
            return np.array(values, dtype=float).reshape(shape)
        batch = np.broadcast_shapes(*(v.shape[:-1] for v in vectors))
        values = function(*(np.moveaxis(v, -1, 0) for v in vectors), _NUMPY.cos, _NUMPY.sin)
        out = np.empty(batch + (len(values),))
        for i, value in enumerate(values):
            out[..., i] = value
        return out.reshape(batch + shape)


def _run(source: str, path: Path) -> dict[str, object]:
    namespace: dict[str, object] = {}
    exec(compile(source, str(path), "exec"), namespace)  # noqa: S102 - our own generated code
    return {name: namespace[name] for name in KERNEL_NAMES}


def load_kernels(tree: PlanarTree, home: np.ndarray, shapes: dict[str, tuple[int, ...]]) -> Kernels:
    """The kernels of ``tree`` from the cache, or derived now (with a progress line on stderr).

    ``home`` fixes the turns of '6d' loops' angles (part of the derivation); ``shapes`` gives
    each kernel's output shape.
    """
    description = tree.description
    key = f"{description.digest}-v{ENGINE_VERSION}"
    header = f"# rpr_mechanism kernels {key}"
    path = cache_directory() / f"{description.name}-{key[:16]}-v{ENGINE_VERSION}.py"
    try:
        source = path.read_text(encoding="utf-8")
        if source.startswith(header + "\n"):
            return Kernels(_run(source, path), shapes)
    except (OSError, UnicodeDecodeError, SyntaxError, KeyError, NameError, TypeError, ValueError):
        pass
    started = time.perf_counter()
    print(
        f"deriving the equations of {description.directory} (once; cached in {path.parent}) ...",
        file=sys.stderr,
        flush=True,
    )
    from rpr_mechanism.derivation import kernel_source  # sympy: imported only to derive

    source = kernel_source(tree, home, header)
    functions = _run(source, path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(
            "w", dir=path.parent, suffix=".tmp", delete=False, encoding="utf-8"
        ) as file:
            file.write(source)
        os.replace(file.name, path)
    except OSError as error:
        print(
            f"could not cache the derivation in {path} ({error}); "
            "it will be derived again next time",
            file=sys.stderr,
        )
    print(
        f"derived {description.directory} in {time.perf_counter() - started:.1f} s",
        file=sys.stderr,
        flush=True,
    )
    return Kernels(functions, shapes)
