"""Crash pulses: the Table A1 library of Kaya & Himmetoglu (2024) and user pulse files.

Conventions: SI units; time in s from the onset of the impact (T0 = 0); acceleration of the
struck car in m/s^2, positive forward; g = 9.80665 m/s^2.

- :func:`library_pulses`, :func:`get_pulse`, :func:`pulse_names`: the 23 library pulses,
  generated from ``pulses.toml`` at any sample rate (default 10 kHz).
- :class:`Pulse`, :func:`pulse_metrics` (am50, apeak, delta-V computed from the samples).
- :func:`read_pulse_csv`, :func:`write_pulse_csv`, :func:`read_pulse_set`: user pulses.
- :func:`resolve_pulses`: the pulse specification every command accepts ("all", names or
  numbers, a CSV, a folder, a TOML set).

Exports (``__all__``): ``DEFAULT_RATE_HZ``, ``G``, ``Pulse``, ``PulseMetrics``,
``PulseResampledWarning``, ``get_pulse``, ``library_pulses``, ``pulse_metrics``,
``pulse_names``, ``read_pulse_csv``, ``read_pulse_set``, ``resolve_pulses``,
``write_pulse_csv``.
"""

from seattune.pulses.io import (
    PulseResampledWarning,
    read_pulse_csv,
    read_pulse_set,
    resolve_pulses,
    write_pulse_csv,
)
from seattune.pulses.library import (
    DEFAULT_RATE_HZ,
    G,
    Pulse,
    PulseMetrics,
    get_pulse,
    library_pulses,
    pulse_metrics,
    pulse_names,
)

__all__ = [
    "DEFAULT_RATE_HZ",
    "G",
    "Pulse",
    "PulseMetrics",
    "PulseResampledWarning",
    "get_pulse",
    "library_pulses",
    "pulse_metrics",
    "pulse_names",
    "read_pulse_csv",
    "read_pulse_set",
    "resolve_pulses",
    "write_pulse_csv",
]
