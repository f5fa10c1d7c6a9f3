"""Visualisation of mjlos runs: Rerun recordings, offscreen MuJoCo video, matplotlib figures.

Each submodule is a thin edge over one library, imported on demand (nothing heavy happens when
this package is imported):

- :mod:`mjlos.viz.rerun_log`: stream a live loop or a finished trajectory into Rerun.
- :mod:`mjlos.viz.video`: render a run offscreen to H.264 mp4; LOS and trails as scene geoms.
- :mod:`mjlos.viz.figures`: top view, time series and eigenvalue figures (matplotlib, Agg).

They read run folders through :mod:`mjlos.experiments.runfolder`.
"""

__all__ = ["figures", "rerun_log", "video"]
