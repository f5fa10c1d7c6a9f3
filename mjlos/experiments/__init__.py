"""The experiment machinery: episodes, seed studies, comparison sweeps, the paper's tables, the
method registry, missions, scenario kinds, metrics and statistics, the run journal.

On every layer below it (``mjlos.core``, ``mjlos.sim``, ``mjlos.tasks``, ``mjlos.baselines``);
``mjlos.viz`` and ``mjlos.tools`` sit on top of it.
"""
