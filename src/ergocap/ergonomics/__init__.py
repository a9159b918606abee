"""Ergonomic risk indices (thesis ch. 3): OCRA (index and checklist), RULA, REBA, NIOSH, report.

Modules: ``ocra_tables`` (versioned tables with sources and confidence tags), ``ocra``
(posture and force stages, the index), ``task`` (task files), ``rula``, ``reba``,
``niosh``, ``report`` (the HTML assessment), ``en1005_3`` (EN 1005-3 force limits, Table 9,
and the joint-torque limits of Table 14 keyed like the ``ergocap.loads`` columns).
"""
