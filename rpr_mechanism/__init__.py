"""Mechanisms as data: a description (URDF + robot.yaml) and Chapter 2 derived from it.

Pure: imports no ROS, bag or plotting code.  :func:`load_mechanism` reads and checks a
description directory; the functions of :mod:`rpr_mechanism.mechanism` compute phi, Gamma,
M, B, A, the singular combination of Eq. (2.9) and their time derivatives, the regular and
modified inverse dynamics (Eqs. 2.8, 2.15) and the forward dynamics, for one state or a batch.
:mod:`~rpr_mechanism.yaml_files` reads every YAML file the tools read (robot.yaml too):
numbers as YAML 1.2 and ROS 2 read them, no key given twice.
"""

from rpr_mechanism.description import Description, load_description
from rpr_mechanism.errors import DescriptionError
from rpr_mechanism.mechanism import Mechanism, load_mechanism

__all__ = ["Description", "DescriptionError", "Mechanism", "load_description", "load_mechanism"]
