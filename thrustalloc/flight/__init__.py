"""Flight code: the lp allocator exported as verified, dependency-free C.

:func:`export_c` writes ``prefix.h`` and ``prefix.c`` for a layout: the library's ``lp``
allocator as it runs by default, in C99 with only ``<math.h>`` and ``<string.h>``, no
dynamic memory and a caller-owned state. :class:`FlightAllocator` builds the same pair
with the system C compiler and loads it with ctypes behind the allocator interface, so
the C code is tested against the library from Python.
"""

from thrustalloc.flight.compiler import CompileError, CompilerNotFound, find_compiler
from thrustalloc.flight.export import FlightSource, export_c
from thrustalloc.flight.loader import FlightAllocator

__all__ = [
    "CompileError",
    "CompilerNotFound",
    "FlightAllocator",
    "FlightSource",
    "export_c",
    "find_compiler",
]
