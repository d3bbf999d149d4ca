"""The switching inverse-dynamics controller: the package's public API.

Re-exported here: the desired motions and the consistent-trajectory planner
of :mod:`rpr_control.trajectory` and the control law of :mod:`rpr_control.law`
(pure numpy; the controller's own copy of the model comes from
:mod:`rpr_plant.model`).  The controller node (:mod:`rpr_control.controller_node`,
the ``rpr-controller`` entry point) needs rclpy and is not imported here.
"""

from __future__ import annotations

from rpr_control.law import (
    CONTROLLER_TYPES,
    MODIFIED,
    REGULAR,
    UNACTUATED_JOINTS,
    ControllerSettings,
    ControlOutput,
    Gains,
    LawTerms,
    SampledController,
    StateTerms,
    binomial_gains,
    command_acceleration,
    command_jerk,
    in_neighbourhood,
    modified_equation,
    modified_law_efforts,
    regular_law_efforts,
    saturate,
    solve_2x2,
    switching_law,
    wrap_angle,
)
from rpr_control.trajectory import (
    THESIS_CONSISTENT_ACCELERATION,
    THESIS_SEXTIC,
    TIME_LAWS,
    DesiredMotion,
    PolynomialTimeLaw,
    SingularPoint,
    StraightLinePath,
    StraightLinePathBatch,
    cubic_time_law,
    deployment_motion,
    find_singular_distance,
    plan_consistent,
    sextic_time_law,
)

__all__ = [
    "CONTROLLER_TYPES",
    "MODIFIED",
    "REGULAR",
    "THESIS_CONSISTENT_ACCELERATION",
    "THESIS_SEXTIC",
    "TIME_LAWS",
    "UNACTUATED_JOINTS",
    "ControlOutput",
    "ControllerSettings",
    "DesiredMotion",
    "Gains",
    "LawTerms",
    "PolynomialTimeLaw",
    "SampledController",
    "SingularPoint",
    "StateTerms",
    "StraightLinePath",
    "StraightLinePathBatch",
    "binomial_gains",
    "command_acceleration",
    "command_jerk",
    "cubic_time_law",
    "deployment_motion",
    "find_singular_distance",
    "in_neighbourhood",
    "modified_equation",
    "modified_law_efforts",
    "plan_consistent",
    "regular_law_efforts",
    "saturate",
    "sextic_time_law",
    "solve_2x2",
    "switching_law",
    "wrap_angle",
]
