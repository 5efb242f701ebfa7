"""Allocators: one module each, one registry (:func:`allocator`)."""

from thrustalloc.allocators.base import (
    Allocator,
    allocator,
    available_allocators,
    get_allocator_class,
    register,
)
from thrustalloc.allocators.pinv import PinvAllocator

__all__ = [
    "Allocator",
    "PinvAllocator",
    "allocator",
    "available_allocators",
    "get_allocator_class",
    "register",
]
