"""Parameter studies: ``ibmflow study STUDY.yaml`` (docs/study.md)."""

from ibmflow.study.config import Study, load_study
from ibmflow.study.engine import StudyError, StudyResult, run_study

__all__ = ["Study", "StudyError", "StudyResult", "load_study", "run_study"]
