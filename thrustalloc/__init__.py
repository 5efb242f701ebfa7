"""thrustalloc: spacecraft thruster control allocation with CDOP diagnostics.

Describe a layout once (:class:`ThrusterConfig`, :func:`load_config`), build an
allocator by name (:func:`~thrustalloc.allocator`), call ``allocate(wrench)`` every control cycle,
and read the :class:`Allocation`: thrusts, status, residual, active set and its CDOP.
"""

from thrustalloc.allocation import ACTIVE_RTOL, LIMIT_RTOL, Allocation, Status
from thrustalloc.allocators import Allocator, allocator, available_allocators
from thrustalloc.allocators.failed import FailedAllocator, failed_allocator
from thrustalloc.analysis import check_layout, com_sweep, failure_tolerance, inscribed_ball
from thrustalloc.cdop_sizes import cdop_summary
from thrustalloc.compare_allocators import CompareRecord, Comparison, compare
from thrustalloc.config import WRENCH_LABELS, ThrusterConfig
from thrustalloc.diagnostics import cdop, pinv_amplification
from thrustalloc.errors import (
    AllocationError,
    BackendError,
    BackendNotFound,
    ConfigError,
    DemandError,
    OptionError,
    SchedulerError,
    ThrustAllocError,
)
from thrustalloc.execution_errors import monte_carlo, subset_study
from thrustalloc.failures import FailedLayout, apply_failures, failure_limits
from thrustalloc.files import Demands, load_config, load_demands, save_config, save_demands
from thrustalloc.flight import export_c
from thrustalloc.pulses import PulseModulator
from thrustalloc.sim import simulate
from thrustalloc.solvers import available_backends
from thrustalloc.spanning import positive_span
from thrustalloc.subset_search import (
    cdop_groups,
    controllable_cdop_groups,
    smallest_cdop_controllable_subset,
    smallest_cdop_subset,
)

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
    "CompareRecord",
    "Comparison",
    "ConfigError",
    "DemandError",
    "Demands",
    "FailedAllocator",
    "FailedLayout",
    "OptionError",
    "PulseModulator",
    "SchedulerError",
    "Status",
    "ThrustAllocError",
    "ThrusterConfig",
    "__version__",
    "allocator",
    "apply_failures",
    "available_allocators",
    "available_backends",
    "cdop",
    "cdop_groups",
    "cdop_summary",
    "check_layout",
    "com_sweep",
    "compare",
    "controllable_cdop_groups",
    "export_c",
    "failed_allocator",
    "failure_limits",
    "failure_tolerance",
    "inscribed_ball",
    "load_config",
    "load_demands",
    "monte_carlo",
    "pinv_amplification",
    "positive_span",
    "save_config",
    "save_demands",
    "simulate",
    "smallest_cdop_controllable_subset",
    "smallest_cdop_subset",
    "subset_study",
]
