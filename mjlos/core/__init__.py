"""The numerical core: the method's equations as small numba-compiled functions, numpy only.

Never imports MuJoCo, dm_control, or any layer above it (``mjlos.sim``, ``mjlos.tasks``,
``mjlos.experiments``, ``mjlos.viz``, ``mjlos.tools``); ``tests/test_layering.py`` pins it.
"""
