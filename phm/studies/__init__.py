"""Whole jobs that use every room: the fleet RUL study (``fleet``, ``rul``), the simulator's
command-line jobs (``simulation``). The domain rooms (``phm.data``, ``features``,
``diagnosis``, ``prognosis``, ``report``) never import this package."""
