"""Flight logs of the real DelFly II (Paparazzi ground-station logs) and their statistics.

* :mod:`.paparazzi`: read any ``.log`` (XML) + ``.data`` pair of the campaign, plain or gzip.
* :mod:`.flight`: :class:`Flight`, every quantity as its own :class:`Series` in SI units and the
  tunnel frame (x upstream, y right facing upstream, z down); :func:`read_flight`.
* :mod:`.sampling`: :func:`sample_like_log` turns a dense simulated trace into a Flight sampled as
  the telemetry sampled the real one.
* :mod:`.statistics`: :func:`summarize`, the one code path for the figures of ``summary.json``.
* :mod:`.shipped`: the five flights of July 2016 shipped in ``data/ojf-2016-07``.

Command line: ``python -m delfly_gym.flightlogs list`` and
``python -m delfly_gym.flightlogs summary LOG [--json]``.

Uses numpy and the standard library only (plus :mod:`delfly_gym.metrics` for the PIV constants).
"""

from .flight import BlockChange, Flight, Series, SettingChange, read_flight
from .paparazzi import LogFormatError, read_data, read_log
from .sampling import DenseTrace, LogRates, sample_like_log
from .shipped import data_dir, resolve_log, shipped_flights, shipped_log_paths
from .statistics import FlightSummary, SummaryConfig, summarize

__all__ = [
    "BlockChange",
    "DenseTrace",
    "Flight",
    "FlightSummary",
    "LogFormatError",
    "LogRates",
    "Series",
    "SettingChange",
    "SummaryConfig",
    "data_dir",
    "read_data",
    "read_flight",
    "read_log",
    "resolve_log",
    "sample_like_log",
    "shipped_flights",
    "shipped_log_paths",
    "summarize",
]
