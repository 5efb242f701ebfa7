"""Shared fixtures and helpers: the paper's data, random layouts and problems, a free
local port, and the allocator x backend cases."""

from __future__ import annotations

import socket

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.allocators import get_allocator_class
from thrustalloc.solvers import LP, QP, get_backend

PAPER_A = np.array(
    [
        [0, 0, 0, 0, 0, 0, 0, 0, -0.2, 0.2, 0, 0, 0.2, -0.2, 0, 0],
        [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -0.4, 0.4, 0, 0, 0.4, -0.4],
        [0.2, -0.2, 0.4, -0.4, -0.2, 0.2, -0.4, 0.4, 0, 0, 0, 0, 0, 0, 0, 0],
    ]
)
PAPER_B = np.array(
    [
        [1, 1, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
        [0, 0, 1, 1, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, -1, -1, -1, -1],
    ],
    dtype=float,
)
PAPER_TABLE1 = np.array(
    [
        [0, 0, 0, 0.01, 0.01, 0.02],
        [0.003, 0.004, 0.005, 0, 0, 0],
        [0.003, 0.004, 0.005, 0.01, 0.02, 0.03],
        [0.004, 0.001, 0.003, 0.01, 0.02, 0.01],
        [0.004, 0.001, 0.012, 0.08, 0.02, 0.01],
    ]
)


@pytest.fixture(scope="session")
def paper16() -> ta.ThrusterConfig:
    return ta.load_config("paper16")


@pytest.fixture(scope="session")
def table1() -> ta.Demands:
    return ta.load_demands("paper-table1")


def random_layout(rng: np.random.Generator, n: int, f_max: float = 1.0) -> ta.ThrusterConfig:
    """Thrusters on a 1 m box with random unit directions."""
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pos = rng.uniform(-1, 1, size=(n, 3))
    return ta.ThrusterConfig(
        names=tuple(f"R{i}" for i in range(n)), positions=pos, directions=dirs, f_max=f_max
    )


def free_port() -> int:
    """A local TCP port nothing listens on (bound once, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---------------------------------------------------------------------- allocator cases
def allocator_kind(name: str) -> str | None:
    """The problem kind (``"lp"``/``"qp"``) an allocator hands its backend; None: closed form."""
    if "backend" not in get_allocator_class(name).option_names():
        return None
    return "lp" if name == "lp" else "qp"


def _allocator_cases() -> list[tuple[str, str | None]]:
    cases: list[tuple[str, str | None]] = []
    for name in ta.available_allocators():
        kind = allocator_kind(name)
        if kind is None:
            cases.append((name, None))
        else:
            cases += [(name, b) for b in ta.available_backends(kind)]
    return cases


#: Every registered allocator with every installed backend of its kind (``None``: a
#: closed form), in registration and backend order.
ALLOCATOR_CASES: list[tuple[str, str | None]] = _allocator_cases()


def exact_cases() -> list[tuple[str, str | None]]:
    """:data:`ALLOCATOR_CASES` without the backends labelled approximate for the kind."""
    return [
        (name, b)
        for name, b in ALLOCATOR_CASES
        if b is None or not get_backend(b).is_approximate(allocator_kind(name))
    ]


# ---------------------------------------------------------------------- random problems
def random_lp(rng, n=16, m_eq=6, m_ub=0, degenerate=False, box_only=False) -> LP:
    """A random feasible LP: ``m_eq`` equality rows met by a point inside ``[0, ub]``."""
    A = rng.standard_normal((m_eq, n))
    ub = rng.uniform(0.5, 1.5, n)
    lb = np.zeros(n)
    x0 = rng.uniform(0, 1, n) * ub
    if degenerate:
        c = rng.integers(1, 3, n).astype(float)  # many equal costs
        x0[rng.random(n) < 0.5] = 0.0  # start from a face: degenerate vertices
    else:
        c = rng.uniform(-1, 2, n)
    kw = {}
    if not box_only:
        kw.update(A_eq=A, b_eq=A @ x0)
    if m_ub:
        G = rng.standard_normal((m_ub, n))
        kw.update(A_ub=G, b_ub=G @ x0 + rng.uniform(0, 0.5, m_ub))
    return LP(c, lb=lb, ub=ub, **kw)


def qp_reference(qp: QP) -> np.ndarray:
    """The minimiser by quadprog (active set), called directly: independent of our backends."""
    quadprog = pytest.importorskip("quadprog")
    n = qp.n
    C = [np.eye(n), -np.eye(n)]
    b = [qp.lb, -qp.ub]
    meq = 0
    if qp.A_eq is not None:
        C.insert(0, qp.A_eq.T)
        b.insert(0, qp.b_eq)
        meq = qp.m_eq
    Cm = np.hstack([c if c.shape[0] == n else c.T for c in C])
    return quadprog.solve_qp(np.array(qp.P), -np.array(qp.q), Cm, np.concatenate(b), meq)[0]
