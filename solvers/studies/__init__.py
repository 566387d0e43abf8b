"""Studies: a case's fields varied over a design, every point's clearing windows and CCT in one batched run.

The layer above the case files (:mod:`solvers.case_files`): :mod:`solvers.studies.design` reads a
study, :mod:`solvers.studies.run` runs it, :mod:`solvers.studies.table` is its answer and
:mod:`solvers.studies.plot` draws its CCT chart.
"""

from .design import MAX_STUDY_BYTES, MAX_STUDY_POINTS, Study, StudyError, Vary, load_study, set_field, study_from_dict
from .run import study
from .table import StudyTable
from .plot import plot_cct

__all__ = ["Study", "StudyError", "StudyTable", "Vary", "load_study", "set_field", "study", "study_from_dict",
           "plot_cct", "MAX_STUDY_POINTS", "MAX_STUDY_BYTES"]
