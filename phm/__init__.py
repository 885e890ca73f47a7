"""The PHM pipeline on top of the simulator: datasets (``phm.data``), features
(``phm.features``), detectors (``phm.diagnosis``), RUL estimators (``phm.prognosis``), reports
(``phm.report``), whole studies (``phm.studies``), pipelines (``phm.pipeline``) and the
command line (``phm.cli``)."""

from simulator.version import __version__

__all__ = ["__version__"]
