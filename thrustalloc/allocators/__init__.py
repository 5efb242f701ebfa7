"""Allocators: one module each, one registry (:func:`~thrustalloc.allocator`).

Registration order (the order :func:`available_allocators` lists): ``pinv`` (the
paper's), ``lp``, ``qp``, ``nullspace``, ``onoff`` (on-times of on/off valves).
"""

# isort: skip_file
from thrustalloc.allocators.base import (
    Allocator,
    allocator,
    available_allocators,
    get_allocator_class,
    register,
)
from thrustalloc.allocators.pinv import PinvAllocator
from thrustalloc.allocators.lp import LpAllocator
from thrustalloc.allocators.qp import QpAllocator
from thrustalloc.allocators.nullspace import NullspaceAllocator
from thrustalloc.allocators.onoff import OnOffAllocator

__all__ = [
    "Allocator",
    "LpAllocator",
    "NullspaceAllocator",
    "OnOffAllocator",
    "PinvAllocator",
    "QpAllocator",
    "allocator",
    "available_allocators",
    "get_allocator_class",
    "register",
]
