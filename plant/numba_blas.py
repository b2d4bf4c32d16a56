"""numba's BLAS and LAPACK without the rest of ``scipy.linalg``: what each program's first kernel
load pays for linear algebra.

numba sets up its CPU target on the first kernel it compiles or loads from its cache, and that
set-up checks for BLAS with ``import scipy.linalg.cython_blas``. Python imports a package
before its module, so that line runs ``scipy/linalg/__init__.py``: every decomposition,
solver, matrix function and special matrix of ``scipy.linalg``, and the array-API layer they
import, none of which a kernel calls. Compiled code reaches BLAS and LAPACK only through the
function pointers of the two Cython modules ``scipy.linalg.cython_blas`` and
``scipy.linalg.cython_lapack``.

:func:`provide_blas_modules` loads those two extension modules from scipy's files under their
own names, without their package's ``__init__``. numba's check then finds them in
``sys.modules``, and a kernel that calls ``np.linalg`` or ``np.dot`` gets the same functions of
the same library as before: the machine code and every result are unchanged. Code that
imports ``scipy.linalg`` itself later gets the whole package as usual (its modules take the two
from ``sys.modules``; ``from scipy.linalg import cython_blas`` finds them there too, though the
package has no attribute of that name).

A program calls it once, before its first kernel loads; calling it again does nothing.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys

#: The modules numba's set-up and its linear algebra import, in ``scipy/linalg``.
BLAS_MODULES = ("cython_blas", "cython_lapack")


def provide_blas_modules() -> None:
    """Load ``scipy.linalg.cython_blas`` and ``scipy.linalg.cython_lapack`` without running
    ``scipy/linalg/__init__.py`` (nothing to do when they are loaded already).

    Raises
    ------
    ImportError
        scipy is not installed, or its ``linalg`` folder has no such extension module.
    """
    import scipy

    folder = os.path.join(os.path.dirname(scipy.__file__), "linalg")
    for name in BLAS_MODULES:
        full_name = f"scipy.linalg.{name}"
        if full_name in sys.modules:
            continue
        found = importlib.machinery.PathFinder.find_spec(name, [folder])
        if found is None or found.origin is None:
            raise ImportError(f"{full_name}: no extension module in {folder}")
        spec = importlib.util.spec_from_file_location(full_name, found.origin)
        module = importlib.util.module_from_spec(spec)
        sys.modules[full_name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[full_name]
            raise
