"""Ergonomic risk (thesis ch. 3): OCRA (index and checklist), RULA, REBA, NIOSH, EN 1005-3, the report.

Entry points
------------
- :func:`assess` → :class:`Assessment` (OCRA per limb with every multiplier and its
  source, checklist, RULA, REBA), :func:`write_html`, :func:`summary_json`;
- :func:`compute_ocra` from a task file (:func:`load_task`), :func:`ocra_checklist`; the
  stateful stages :class:`PostureExposure` and :class:`ForceExposure`;
- :func:`rula_scores`, :func:`reba_scores` (per frame, one side);
- :func:`lifting_index` (revised NIOSH), :func:`load_lifting_tasks`;
- EN 1005-3: :func:`fb_n` (Table 9), :func:`joint_torque_limits` (Table 14).

Modules: ``ocra_tables`` (versioned tables with sources and confidence tags), ``ocra``,
``task``, ``rula``, ``reba``, ``niosh``, ``en1005_3``, ``assessment``, ``report``.

Each name is imported from its module on first use (:mod:`ergocap._lazy`): a task file or one scorer
does not import every method and the report.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    ".assessment": ("MAX_GAP_SHARE", "Assessment", "assess", "assessment_from_stages"),
    ".en1005_3": ("fb_n", "joint_torque_limits"),
    ".niosh": ("LiftingTask", "lifting_index", "load_lifting_tasks"),
    ".ocra": ("ForceExposure", "LimbOcra", "PostureConfig", "PostureExposure", "PostureResult", "compute_ocra",
              "ocra_checklist"),
    ".ocra_tables": ("TABLES", "get_tables"),
    ".reba": ("RebaConfig", "RebaResult", "reba_scores"),
    ".report": ("summary_json", "write_html"),
    ".rula": ("RulaConfig", "RulaResult", "rula_scores"),
    ".task": ("TaskFile", "load_task", "task_from_dict"),
})

if TYPE_CHECKING:  # the same names, for type checkers and tests/architecture
    from .assessment import MAX_GAP_SHARE, Assessment, assess, assessment_from_stages
    from .en1005_3 import fb_n, joint_torque_limits
    from .niosh import LiftingTask, lifting_index, load_lifting_tasks
    from .ocra import (
        ForceExposure,
        LimbOcra,
        PostureConfig,
        PostureExposure,
        PostureResult,
        compute_ocra,
        ocra_checklist,
    )
    from .ocra_tables import TABLES, get_tables
    from .reba import RebaConfig, RebaResult, reba_scores
    from .report import summary_json, write_html
    from .rula import RulaConfig, RulaResult, rula_scores
    from .task import TaskFile, load_task, task_from_dict
