"""The ROS 2 wire contract of rpr_singularity_control and the kit every node uses.

Imports nothing of the other packages.  Modules: :mod:`~rpr_interfaces.topics`
(names, types, frame), :mod:`~rpr_interfaces.qos` (QoS profiles),
:mod:`~rpr_interfaces.cdr` (the per-step messages as CDR bytes),
:mod:`~rpr_interfaces.command_interface` (joint_state or ros2_control's
forward commands, and how unstamped commands pair with the states),
:mod:`~rpr_interfaces.contract` (joint, effort and status names, diagnostic
keys, events, exit codes), :mod:`~rpr_interfaces.node_kit` (parameter specs,
--help, one node ``main()``), :mod:`~rpr_interfaces.realtime` (CPU wake-up
latency and SCHED_FIFO requests), :mod:`~rpr_interfaces.domain_probe`
(the nodes already on a ROS domain, for rpr-run).
"""

__all__ = [
    "cdr",
    "command_interface",
    "contract",
    "domain_probe",
    "node_kit",
    "qos",
    "realtime",
    "topics",
]
