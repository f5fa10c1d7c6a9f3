"""Visualisation of mjlos runs: Rerun recordings, offscreen MuJoCo video, matplotlib figures.

Each submodule is a thin edge over one library, imported on demand (nothing heavy happens when
this package is imported):

- :mod:`mjlos.viz.rundir`: read a finished run directory (the data contract of the tools).
- :mod:`mjlos.viz.rerun_log`: stream a live loop or a finished trajectory into Rerun.
- :mod:`mjlos.viz.video`: render a run offscreen to H.264 mp4; LOS and trails as scene geoms.
- :mod:`mjlos.viz.figures`: top view, time series and eigenvalue figures (matplotlib, Agg).
"""

__all__ = ["figures", "rerun_log", "rundir", "video"]
