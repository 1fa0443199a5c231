"""Euro NCAP whiplash criteria from a time series of any source (model, sled test, simulator).

    schema    the time-series CSV schema (channels, units, signs), TimeSeries, CSV read/write
    filters   SAE J211-1 CFC filters and the J211 frequency-response corridor
    whiplash  NIC, Nkm, neck loads, T1a, HrCt, vr, NDI and seat travel -> Criteria
    definitions  each criterion defined once, over the array backend
    backend   that backend: EXACT (numpy, the criteria) and Smooth(eps) (CasADi, gradients)
    isomme    ISO-MME (ISO/TS 13499) sled tests read into the schema, and written from it

Definitions and every open choice: ``docs/criteria.md``.

Exports (``__all__``): ``CHANNELS``, ``CRITERIA_KEYS``, ``Channel``, ``Criteria``,
``REQUIRED_CHANNELS``, ``TimeSeries``, ``cfc_filter``, ``cfc_response_db``,
``compute_criteria``, ``j211_corridor``, ``read_timeseries_csv``, ``write_timeseries_csv``.
"""

from seattune.criteria.filters import cfc_filter, cfc_response_db, j211_corridor
from seattune.criteria.schema import (CHANNELS, REQUIRED_CHANNELS, Channel, TimeSeries,
                                      read_timeseries_csv, write_timeseries_csv)
from seattune.criteria.whiplash import CRITERIA_KEYS, Criteria, compute_criteria

__all__ = [
    "CHANNELS", "CRITERIA_KEYS", "Channel", "Criteria", "REQUIRED_CHANNELS", "TimeSeries",
    "cfc_filter", "cfc_response_db", "compute_criteria", "j211_corridor", "read_timeseries_csv",
    "write_timeseries_csv",
]
