"""Everything around the nodes of rpr_singularity_control: runs, recordings, reports.

The top floor: it imports rpr_interfaces, rpr_plant and rpr_control, and
nothing imports it.  Importing the package imports none of its modules; only
:mod:`~rpr_analysis.record` and :mod:`~rpr_analysis.replay` load rclpy.

Public modules:

- :mod:`~rpr_analysis.scenarios`: ``config/scenarios.yaml`` and
  ``config/manipulator.yaml`` turned into validated run definitions, and the
  nodes' ROS parameters for one scenario;
- :mod:`~rpr_analysis.offline`: the offline engine (plant and controller in
  one process, one run or a batch) and its :class:`~rpr_analysis.offline.TimeSeries`;
- :mod:`~rpr_analysis.metrics`: the figures of the thesis' Tables 2-9 from a
  time series;
- :mod:`~rpr_analysis.sweep`: grids of controller settings around a scenario;
- :mod:`~rpr_analysis.study` (``rpr-study``): robustness studies, grids times Monte
  Carlo draws of noise, delay and model error, run on Dask;
- :mod:`~rpr_analysis.tables` and :mod:`~rpr_analysis.plots`: Tables 2-9 as
  text and markdown, the thesis' figures;
- :mod:`~rpr_analysis.bagio`: a recorded bag read back as a time series, or
  as its raw messages;
- :mod:`~rpr_analysis.sim` (``rpr-sim``), :mod:`~rpr_analysis.report`
  (``rpr-report``), :mod:`~rpr_analysis.run` (``rpr-run``) and
  :mod:`~rpr_analysis.plan` (``rpr-plan``, a scenario checked before it
  runs): the command-line tools;
- :mod:`~rpr_analysis.record` (``rpr-record``) and
  :mod:`~rpr_analysis.replay` (``rpr-replay``): the recorder and replay
  nodes.

:mod:`~rpr_analysis.cli` holds what the command-line tools share (the
one-line error); it is not part of the public API.
"""

__all__ = [
    "bagio",
    "metrics",
    "offline",
    "plan",
    "plots",
    "record",
    "replay",
    "report",
    "run",
    "scenarios",
    "sim",
    "study",
    "sweep",
    "tables",
]
