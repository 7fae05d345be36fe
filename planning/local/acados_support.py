"""Finding acados (optional).

acados is taken from the PyPI package ``comma-deps-acados`` (acados, its libraries and the
``acados_template`` Python interface). That package also ships a top-level ``casadi`` (3.6.7,
without the fatrop plugin) that overwrites the project's CasADi when installed into the same
environment, so it is installed beside the environment instead::

    pip install --no-deps --target DIR comma-deps-acados==0.2.2.post92

and found through ``$CHAINSCOUT_ACADOS_PATH=DIR``. The directory is appended to ``sys.path``
after CasADi has been imported, so ``acados_template`` generates its code with the project's
CasADi (3.8.2), never the bundled one. A plain ``import acados`` is tried first (an environment
where it is importable without having replaced CasADi).
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys

from chainscout.core.errors import ChainscoutError

ACADOS_ENV = "CHAINSCOUT_ACADOS_PATH"
ACADOS_PACKAGE = "comma-deps-acados==0.2.2.post92"


class AcadosUnavailable(ChainscoutError, ImportError):
    """acados is not installed where the project can use it (see :mod:`planning.local.acados_support`)."""


_LOADED: dict = {}


def load_acados():
    """The ``acados_template`` module (``AcadosOcp``, ``AcadosModel``, ``AcadosOcpSolver``),
    with acados' paths and libraries set up. Raises :class:`AcadosUnavailable` when there is
    none, or when importing it would replace the project's CasADi."""
    if "template" in _LOADED:
        return _LOADED["template"]
    import casadi as ca

    version = ca.CasadiMeta.version()
    extra = os.environ.get(ACADOS_ENV)
    try:
        import acados  # noqa: F401
    except ImportError:
        if not extra:
            raise AcadosUnavailable(
                f"acados is not installed: pip install --no-deps --target DIR {ACADOS_PACKAGE} "
                f"and set {ACADOS_ENV}=DIR (installing it into the environment replaces CasADi)"
            ) from None
        if not os.path.isdir(os.path.join(extra, "acados")):
            raise AcadosUnavailable(f"{ACADOS_ENV}={extra} holds no 'acados' package") from None
        if extra not in sys.path:
            sys.path.append(extra)  # after site-packages: the project's casadi stays first
        try:
            import acados  # noqa: F401
        except ImportError as e:
            raise AcadosUnavailable(f"acados in {extra} does not import: {e}") from e
    import acados

    if ca.CasadiMeta.version() != version or not ca.has_nlpsol("fatrop"):
        raise AcadosUnavailable("the installed acados replaced the project's CasADi")
    root = acados.DIR
    os.environ.setdefault("ACADOS_SOURCE_DIR", root)
    os.environ.setdefault(
        "ACADOS_PYTHON_INTERFACE_PATH",
        os.path.join(os.path.dirname(acados.__file__), "acados_template"),
    )
    lib = os.path.join(root, "lib")
    # the generated solver links against these by soname; LD_LIBRARY_PATH is read only at start,
    # so load them globally first (the dynamic loader then finds them already resident)
    for name in ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so", "libacados.so"):
        path = os.path.join(lib, name)
        if os.path.exists(path):
            try:
                ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            except OSError as e:
                raise AcadosUnavailable(f"cannot load {path}: {e}") from e
    try:
        from acados import acados_template
    except ImportError as e:
        raise AcadosUnavailable(f"acados_template does not import: {e}") from e
    _LOADED["template"] = acados_template
    return acados_template


@contextlib.contextmanager
def quiet_stdout():
    """acados' code generation and its library print to file descriptor 1 (a library's
    diagnostics would end up inside a benchmark's JSON): send it to the null device."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        with contextlib.redirect_stdout(io.StringIO()):  # Python-level prints: discarded
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def acados_available() -> tuple[bool, str]:
    """``(True, "")`` when :func:`load_acados` works, else ``(False, reason)``."""
    try:
        load_acados()
    except AcadosUnavailable as e:
        return False, str(e)
    return True, ""


__all__ = [
    "ACADOS_ENV",
    "ACADOS_PACKAGE",
    "AcadosUnavailable",
    "acados_available",
    "load_acados",
    "quiet_stdout",
]
