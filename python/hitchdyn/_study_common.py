"""What the figures of the study share: its speeds, thresholds and small helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._model import deg, kph

#: Speeds of the study (SI; named in km/h and mph as in the paper).
U_FIG2 = kph(120.0)
U_FIG5 = 70.0 * 0.44704  # 70 mph [m/s]
U_LOW = kph(15.0)
THETA_FIG10 = deg(28.0)

#: Thresholds of the findings, documented in the report.
F1_NEAR = 0.5          # |lambda_vehicle,combination - lambda_bicycle| / |lambda_bicycle| <= 0.5
F3_OVERSHOOT = 0.01    # hitch-angle overshoot above 1 % of its final value counts as oscillation
F7_SMALL = 0.10        # every pole moves by at most 10 % of its magnitude
F8_DB = 1.0            # largest Bode magnitude difference <= 1 dB
F8_STEP = 10.0         # largest step-response difference <= 10 % of the peak
F9_ERR = 10.0          # linear-model errors <= 10 % of the nonlinear model's peak


def _save(fig, out: Path, name: str) -> str:
    from ._figstyle import save

    return save(fig, out, name)


def _monotone(y: np.ndarray, sign: int) -> bool:
    """Strictly monotone: sign = -1 decreasing, +1 increasing."""
    d = np.diff(np.asarray(y, dtype=float))
    return bool(np.all(sign * d > 0))


def _pair_ok(ev) -> bool:
    return all(np.isfinite(ev))
