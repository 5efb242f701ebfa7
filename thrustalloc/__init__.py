"""thrustalloc: spacecraft thruster control allocation with CDOP diagnostics.

Describe a layout once (:class:`ThrusterConfig`, :func:`load_config`), build an
allocator by name (:func:`allocator`), call ``allocate(wrench)`` every control cycle,
and read the :class:`Allocation`: thrusts, status, residual, active set and its CDOP.
"""

from thrustalloc.allocation import ACTIVE_RTOL, LIMIT_RTOL, Allocation, Status
from thrustalloc.allocators import Allocator, allocator, available_allocators
from thrustalloc.config import WRENCH_LABELS, ThrusterConfig
from thrustalloc.diagnostics import cdop, cdop_groups, pinv_amplification, smallest_cdop_subset
from thrustalloc.errors import (
    AllocationError,
    BackendError,
    BackendNotFound,
    ConfigError,
    DemandError,
    OptionError,
    ThrustAllocError,
)
from thrustalloc.files import Demands, load_config, load_demands, save_config, save_demands

__version__ = "0.1.0"

__all__ = [
    "ACTIVE_RTOL",
    "LIMIT_RTOL",
    "WRENCH_LABELS",
    "Allocation",
    "AllocationError",
    "Allocator",
    "BackendError",
    "BackendNotFound",
    "ConfigError",
    "DemandError",
    "Demands",
    "OptionError",
    "Status",
    "ThrustAllocError",
    "ThrusterConfig",
    "__version__",
    "allocator",
    "available_allocators",
    "cdop",
    "cdop_groups",
    "load_config",
    "load_demands",
    "pinv_amplification",
    "save_config",
    "save_demands",
    "smallest_cdop_subset",
]
