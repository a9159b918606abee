"""Ergonomic risk indices (thesis ch. 3): OCRA (index and checklist), RULA, REBA, NIOSH, report.

Modules: ``ocra_tables`` (versioned tables with sources and confidence tags), ``ocra``
(posture and force stages, the index), ``task`` (task files), ``rula``, ``reba``,
``niosh``, ``report`` (the HTML assessment).
"""
