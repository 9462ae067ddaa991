"""Design studies of CraneAirship.fmu at scale: a study file names the FMU, fixed start values,
the swept variables and the metrics; the runs go to a Dask cluster in batches (fmpy on the
workers), results are appended to a CSV as batches finish (a stopped study resumes), and a
report draws heat maps of the peak swing with its 2° contour."""

from .study import Study, StudyError, load_study

__all__ = ["Study", "StudyError", "load_study"]
