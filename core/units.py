"""Named unit factors, written once: SI inside the project, these at its edges (RSI millimetres,
nanosecond stamps, millisecond reports). Integers where the factor is exact and meets integer
nanosecond stamps; floats where it meets floats."""

from __future__ import annotations

import math

NS_PER_S = 1_000_000_000
NS_PER_MS = 1_000_000
NS_PER_US = 1_000
MS_PER_NS = 1e-6
US_PER_S = 1e6
MS_PER_S = 1000.0  # also: the IPOC counts milliseconds
MM_PER_M = 1000.0  # RSI and the stand-ins speak millimetres
S_PER_H = 3600.0
MIB = 1024 * 1024
DEG_PER_RAD = 180.0 / math.pi  # RSI and the stand-ins speak degrees
RAD_PER_DEG = math.pi / 180.0
