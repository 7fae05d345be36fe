"""Compiled CasADi NLP solvers: the problem's functions generated as C, built into a shared
library with the system C compiler, cached on disk and loaded back into ``nlpsol``.

The interpreted solver evaluates the NLP's expression graphs (objective, constraints, their
gradient, Jacobian and the Lagrangian's Hessian) through CasADi's virtual machine; the compiled
one runs the same operations as straight-line C. Both call the same solver (fatrop or ipopt)
with the same options, so they follow the same iterates up to the compiler's floating point
(the C keeps CasADi's operation order; with ``-O1`` and no ``-ffast-math`` the results agree to
the last bit on the problems of :mod:`planning.local.nmpc`).

Cache: ``<cache>/nlp/<key>.so`` where ``key`` hashes the generated source, the compiler and its
flags and the CasADi version, so a changed problem (another horizon, weight or obstacle count)
builds anew and an unchanged one is loaded in milliseconds. The directory is
``$CHAINSCOUT_CACHE_DIR``, else ``$XDG_CACHE_HOME/chainscout``, else ``~/.cache/chainscout``.
A library is compiled to a private temporary name and renamed into place (atomic on one file
system), so concurrent processes building the same key never load a half-written file; the
loser of such a race simply replaces the file with an identical one.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from chainscout.core.errors import ChainscoutError

COMPILED_MODES = ("auto", "on", "off")
DEFAULT_FLAGS = ("-O1",)
"""``-O1``: about 1.9x faster evaluation than the interpreter on the NMPC, 12 s to build its
1.6 MB of C on this class of machine; ``-O2`` evaluates no faster and builds 60 % longer,
``-O0`` builds in 3 s but evaluates only 1.4x faster (see the notes of the benchmark)."""


class CompileError(ChainscoutError, RuntimeError):
    """The NLP could not be compiled or loaded (raised only where compilation is required)."""


@dataclass(frozen=True)
class CompileReport:
    """How a solver was obtained.

    Attributes
    ----------
    compiled : bool
        True when the solver runs the compiled library.
    reason : str
        ``"cached"``, ``"built"``, ``"off"`` or why the interpreted path is used.
    path : str or None
        The shared library, when compiled.
    build_s : float
        Seconds spent compiling (0 when cached or interpreted).
    """

    compiled: bool
    reason: str
    path: str | None = None
    build_s: float = 0.0


def cache_dir(override: str | os.PathLike | None = None) -> Path:
    """The cache root: ``override``, ``$CHAINSCOUT_CACHE_DIR``, ``$XDG_CACHE_HOME/chainscout`` or
    ``~/.cache/chainscout``, in that order."""
    if override:
        return Path(override)
    env = os.environ.get("CHAINSCOUT_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "chainscout"


COMPILE_ENV = "CHAINSCOUT_COMPILE"
"""Environment variable that decides what ``"auto"`` means: ``off`` (interpret: no build wait,
e.g. short runs or a test suite on a fresh machine), ``on`` (require the build), unset or
``auto`` (build when a compiler is there). An explicit ``"on"``/``"off"`` is never overridden."""


def auto_mode() -> str:
    """What ``"auto"`` resolves to under :data:`COMPILE_ENV`; a bad value is a ``ConfigError``
    naming the variable."""
    from chainscout.core.errors import ConfigError

    v = os.environ.get(COMPILE_ENV, "").strip().lower() or "auto"
    if v not in COMPILED_MODES:
        raise ConfigError(f"${COMPILE_ENV} must be one of {COMPILED_MODES}, got {v!r}")
    return v


def find_compiler(compiler: str | None = None) -> str | None:
    """The C compiler to use: ``compiler``, ``$CC``, else ``cc`` or ``gcc`` on the PATH; None if
    there is none."""
    for c in (compiler, os.environ.get("CC"), "cc", "gcc"):
        if c:
            path = shutil.which(c)
            if path:
                return path
    return None


def source_key(source: bytes, compiler: str, flags) -> str:
    """Cache key of a generated source built by ``compiler`` with ``flags``."""
    import casadi as ca

    h = hashlib.sha256()
    h.update(source)
    h.update(b"\0" + os.path.basename(compiler).encode())
    h.update(b"\0" + " ".join(flags).encode())
    h.update(b"\0" + ca.CasadiMeta.version().encode())
    return h.hexdigest()[:24]


def build_library(
    solver_fn, name: str, compiler: str, flags, root: Path
) -> tuple[Path, bool, float]:
    """Generate ``solver_fn``'s dependencies as C, and compile them unless a library of the same
    key is cached. Returns ``(library path, built now, build seconds)``; raises on failure."""
    import time

    lib_dir = root / "nlp"
    lib_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib_dir, prefix=".gen-") as tmp:
        # generate_dependencies writes into the working directory: generate in a private one
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            c_file = solver_fn.generate_dependencies(f"{name}.c", {"with_header": False})
        finally:
            os.chdir(cwd)
        src = Path(tmp) / c_file
        key = source_key(src.read_bytes(), compiler, flags)
        lib = lib_dir / f"{name}-{key}.so"
        if lib.exists():
            return lib, False, 0.0
        t = time.perf_counter()
        out = Path(tmp) / "out.so"
        cmd = [compiler, "-shared", "-fPIC", *flags, str(src), "-o", str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise CompileError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[:500]}")
        # the temporary directory is inside the cache directory: os.replace is a rename on one
        # file system, so another process sees either no library or the whole one
        os.replace(out, lib)
        return lib, True, time.perf_counter() - t


def compiled_nlpsol(
    name: str,
    solver: str,
    nlp: dict,
    opts: dict,
    mode: str = "auto",
    flags=DEFAULT_FLAGS,
    cache: str | os.PathLike | None = None,
    compiler: str | None = None,
):
    """``ca.nlpsol(name, solver, nlp, opts)``, compiled when ``mode`` allows.

    Parameters
    ----------
    name, solver, nlp, opts
        As for ``casadi.nlpsol`` (``opts["expand"]`` applies to the interpreted build, which
        the generated code is made from).
    mode : {"auto", "on", "off"}
        ``"off"``: interpreted. ``"auto"``: compiled, or interpreted when there is no compiler
        or the build fails (the reason is reported). ``"on"``: compiled or :class:`CompileError`.
    flags : sequence of str
        Compiler flags (part of the cache key).
    cache : path, optional
        Cache root (default :func:`cache_dir`).
    compiler : str, optional
        C compiler (default :func:`find_compiler`).

    Returns
    -------
    (casadi.Function, CompileReport)
    """
    import casadi as ca

    if mode not in COMPILED_MODES:
        raise ValueError(f"compiled mode must be one of {COMPILED_MODES}, got {mode!r}")
    reason = "off"
    if mode == "auto":
        mode = auto_mode()
        reason = f"off (${COMPILE_ENV})"
    interpreted = ca.nlpsol(name, solver, nlp, opts)
    if mode == "off":
        return interpreted, CompileReport(False, reason)
    cc = find_compiler(compiler)
    try:
        if cc is None:
            raise CompileError(f"no C compiler found (tried {compiler or '$CC, cc, gcc'})")
        lib, built, build_s = build_library(interpreted, name, cc, tuple(flags), cache_dir(cache))
        # the library holds the expanded functions already; expand would look for expressions
        load_opts = {k: v for k, v in opts.items() if k != "expand"}
        fn = ca.nlpsol(name, solver, str(lib), load_opts)
    except (CompileError, OSError, RuntimeError) as e:
        if mode == "on":
            raise e if isinstance(e, CompileError) else CompileError(str(e)) from e
        return interpreted, CompileReport(False, f"interpreted: {e}")
    return fn, CompileReport(True, "built" if built else "cached", str(lib), build_s)


__all__ = [
    "COMPILE_ENV",
    "COMPILED_MODES",
    "auto_mode",
    "DEFAULT_FLAGS",
    "CompileError",
    "CompileReport",
    "build_library",
    "cache_dir",
    "compiled_nlpsol",
    "find_compiler",
    "source_key",
]
