r"""What a thruster layout can do: controllability, failures and the attainable wrench set.

The questions of a design review, answered from ``D`` and the thrust limits alone:

* does the layout control all six degrees of freedom with push-only thrusters
  (:func:`~thrustalloc.spanning.positive_span`), and which single and double
  thruster failures keep that (:func:`failure_tolerance`, :mod:`.tolerance`);
* how large a torque and force it can make along each body axis
  (:func:`axis_extremes`: the support function of the attainable set, and the largest
  *pure* wrench along the axis, found by linear programming; :mod:`.attainable`);
* how large a wrench it can make in *every* direction (:func:`inscribed_ball`,
  :mod:`.ball`);
* how all of that changes as the centre of mass moves (:func:`com_sweep`, :mod:`.com`);
* all of it at once, from one pass over the facet table (:func:`check_layout`, the
  report of ``thrustalloc check``; :mod:`.report`).

The attainable set is the zonotope :math:`Z = \\{D F : f_{min} \\le F \\le f_{max}\\}`.
"""

from __future__ import annotations

from thrustalloc.analysis.attainable import AXES, AxisExtremes, axis_extremes, support_function
from thrustalloc.analysis.ball import BALL_RTOL, InscribedBall, inscribed_ball
from thrustalloc.analysis.com import ComSweepPoint, com_sweep
from thrustalloc.analysis.report import CheckReport, check_layout
from thrustalloc.analysis.tolerance import FailureTolerance, failure_tolerance
from thrustalloc.diagnostics import characteristic_length

__all__ = [
    "AXES",
    "BALL_RTOL",
    "AxisExtremes",
    "CheckReport",
    "ComSweepPoint",
    "FailureTolerance",
    "InscribedBall",
    "axis_extremes",
    "characteristic_length",
    "check_layout",
    "com_sweep",
    "failure_tolerance",
    "inscribed_ball",
    "support_function",
]
