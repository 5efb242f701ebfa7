"""Shared fixtures: the paper's data, random layouts and a free local port."""

from __future__ import annotations

import socket

import numpy as np
import pytest

import thrustalloc as ta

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
