"""Backend protocol shared by every solver wrapper.

A :class:`Backend` describes one solver (what it solves, which modules it needs, how
to install it) and turns a neutral :class:`~thrustalloc.solvers.problems.LP` or
:class:`~thrustalloc.solvers.problems.QP` into a :class:`Prepared` problem.  A
:class:`Prepared` problem is set up once per problem *structure* (matrices and sizes)
and then solved many times with new vectors: that is the hot path of a control loop.

Rules every backend follows:

* nothing is imported at module import time; :attr:`Backend.requires` lists the modules
  the backend needs, :meth:`Backend.available` probes them with
  :func:`importlib.util.find_spec`, and the real import happens in
  :meth:`Backend.prepare`;
* the backend's own statuses are mapped to :class:`~thrustalloc.solvers.SolverStatus`
  (anything unknown becomes ``FAILED``, the backend's wording is kept in ``Solution.raw_status``);
* any exception raised by the backend is re-raised as
  :class:`~thrustalloc.errors.BackendError` naming the backend.
"""

from __future__ import annotations

import abc
import importlib.util
from collections.abc import Mapping
from typing import Any

from thrustalloc.errors import BackendError, BackendNotFound, ThrustAllocError

from .prepared import Prepared
from .problems import LP, QP

__all__ = ["Backend", "Prepared", "module_available"]

_module_cache: dict[str, bool] = {}


def module_available(name: str) -> bool:
    """Tell whether a module can be imported, without importing it.

    Parameters
    ----------
    name : str
        Top-level module name (``"daqp"``, ``"highspy"``, ...).

    Returns
    -------
    bool
        Result of :func:`importlib.util.find_spec`, cached per name.
    """
    found = _module_cache.get(name)
    if found is None:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        _module_cache[name] = found
    return found


class Backend(abc.ABC):
    """One solver the project can use.

    Attributes
    ----------
    name : str
        Name used by :func:`~thrustalloc.solvers.get_backend`.
    kinds : frozenset of str
        Problem kinds it solves, a subset of ``{"lp", "qp"}``.
    requires : tuple of str
        Modules it imports at preparation (probed with ``find_spec``).
    approximate : frozenset of str
        Problem kinds for which its answers, at the settings used, do not meet the
        tight tolerances the project checks (LP objective to 1e-8 relative; QP
        minimiser to 1e-6 in ``x``, also on ill-conditioned problems such as
        ``P = D'D + 1e-6 I`` with ``D`` of rank 6); see the subclass docstring for
        why. Empty for an exact backend.
    install : str
        The pip command that installs what it needs.
    defaults : dict
        Settings passed to the backend unless overridden in :meth:`prepare`.

    Examples
    --------
    >>> from thrustalloc.solvers import get_backend
    >>> daqp = get_backend("daqp")
    >>> daqp.name, sorted(daqp.kinds), daqp.is_approximate("qp")
    ('daqp', ['lp', 'qp'], False)
    """

    name: str = ""
    kinds: frozenset[str] = frozenset()
    requires: tuple[str, ...] = ()
    approximate: frozenset[str] = frozenset()
    install: str = ""
    defaults: Mapping[str, Any] = {}

    def is_approximate(self, kind: str) -> bool:
        """Tell whether answers to problems of ``kind`` (``"lp"``/``"qp"``) are approximate."""
        return kind in self.approximate

    def available(self) -> bool:
        """Tell whether every required module is installed (without importing it).

        Returns
        -------
        bool
            True when :func:`importlib.util.find_spec` finds every module.
        """
        return all(module_available(m) for m in self.requires)

    def prepare(self, problem: LP | QP, **settings: Any) -> Prepared:
        """Set the problem up once for repeated solves.

        Parameters
        ----------
        problem : LP or QP
            The problem; its matrices are fixed from now on.
        **settings
            Backend settings overriding :attr:`defaults`.

        Returns
        -------
        Prepared
            Call its ``solve`` method, with updated vectors if needed.

        Raises
        ------
        BackendNotFound
            The backend is not installed.
        ValueError
            The backend does not solve this problem kind.
        BackendError
            The backend refused the problem or the settings.
        """
        if isinstance(problem, LP):
            kind = "lp"
        elif isinstance(problem, QP):
            kind = "qp"
        else:
            raise TypeError(f"expected an LP or a QP, found {type(problem).__name__}")
        if kind not in self.kinds:
            raise ValueError(f"backend {self.name!r} does not solve {kind.upper()}s")
        if not self.available():
            raise BackendNotFound(
                f"backend {self.name!r} is not installed; install it with: {self.install}"
            )
        opts = {**self.defaults, **settings}
        try:
            return self._prepare(problem, opts)
        except ThrustAllocError:
            raise
        except ImportError as exc:
            raise BackendNotFound(
                f"backend {self.name!r} cannot be imported ({exc}); "
                f"install it with: {self.install}"
            ) from exc
        except Exception as exc:
            raise BackendError(f"{self.name}: {type(exc).__name__}: {exc}") from exc

    @abc.abstractmethod
    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        """Import the backend and build the :class:`Prepared` problem."""

    def __repr__(self) -> str:
        kinds = ",".join(sorted(self.kinds))
        return f"<Backend {self.name!r} kinds={kinds} approximate={sorted(self.approximate)}>"
