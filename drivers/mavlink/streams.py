"""What the link asks an ArduSub vehicle for, and what it measures of what comes (pure).

- ``stream_requests``: the MAV_CMD_SET_MESSAGE_INTERVAL requests of the link
  (depth message, ATTITUDE, the EKF's LOCAL_POSITION_NED, VFR_HUD,
  GLOBAL_POSITION_INT and the IMU's HIGHRES_IMU at the control rate; SCALED_IMU2, SERVO_OUTPUT_RAW and
  EKF_STATUS_REPORT at 10 Hz; SYS_STATUS at 1 Hz); a lockstep simulator
  sends one depth message per control period.
- ``RateMeter``: the rate each requested message actually arrives at,
  reported next to the requested one (``LinkStats.detail``).
- ``VehicleParams``-side facts read with PARAM_REQUEST_READ
  (``PARAMS_TO_READ``) and ``pilot_gains_from_params``: ArduSub's joystick
  gain exactly as ``Sub::init_joystick`` derives it from JS_GAIN_DEFAULT,
  JS_GAIN_MIN, JS_GAIN_MAX and JS_THR_GAIN.

Measured on ArduSub 4.7 SITL: it sends each message at the requested rate up
to about 100 Hz (eight asked at 100 Hz: 99.9 Hz each; fifteen asked at 200 Hz:
~118 Hz each, its send budget; 400 Hz is refused with MAV_RESULT_DENIED). It
reads the pressure sensor at 10 Hz, so SCALED_PRESSURE2's value changes about
10 times a second whatever the rate; LOCAL_POSITION_NED comes only once the
EKF has an origin (``SET_GPS_GLOBAL_ORIGIN``), GLOBAL_POSITION_INT always.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from drivers.mavlink import codec

GCS_SYSID_PARAMS = ("MAV_GCS_SYSID", "SYSID_MYGCS")
"""The GCS system id parameter: ``MAV_GCS_SYSID`` in ArduSub 4.7, ``SYSID_MYGCS`` in 4.1-4.5."""
PILOT_GAIN_PARAMS = ("JS_GAIN_DEFAULT", "JS_GAIN_MIN", "JS_GAIN_MAX", "JS_THR_GAIN")


@dataclass(frozen=True, slots=True)
class StreamRequest:
    """One message the link asks for: its name and the interval, us."""

    name: str
    interval_us: int

    @property
    def rate_hz(self) -> float:
        """Requested rate, Hz."""
        return 1e6 / self.interval_us


def stream_requests(depth_message: str, rate_hz: float) -> tuple[StreamRequest, ...]:
    """The link's message-interval requests for a control rate ``rate_hz``."""
    fast = int(round(1e6 / rate_hz))
    slow = max(fast, 100_000)
    return (
        StreamRequest(depth_message, fast),
        StreamRequest("ATTITUDE", fast),
        StreamRequest("LOCAL_POSITION_NED", fast),
        StreamRequest("VFR_HUD", fast),
        StreamRequest("GLOBAL_POSITION_INT", fast),
        StreamRequest("HIGHRES_IMU", fast),
        StreamRequest("SCALED_IMU2", slow),
        StreamRequest("SERVO_OUTPUT_RAW", slow),
        StreamRequest("EKF_STATUS_REPORT", slow),
        StreamRequest("SYS_STATUS", 1_000_000),
    )


SPECIFIC_GRAVITY_PARAM = "BARO_SPEC_GRAV"
"""ArduSub's water setting: its depth is (ground pressure - pressure) / (9800 Pa/m x this), 1.0 fresh, 1.024 sea."""


def params_to_read(surface_param: str) -> tuple[str, ...]:
    """Parameters the link reads from the vehicle at (re)connection."""
    return (surface_param, SPECIFIC_GRAVITY_PARAM, *PILOT_GAIN_PARAMS, *GCS_SYSID_PARAMS)


def pilot_gains_from_params(values: Mapping[str, float]) -> codec.PilotGains | None:
    """ArduSub's joystick gain from its parameters (``Sub::init_joystick``), or None if incomplete.

    ``gain = constrain(JS_GAIN_DEFAULT, JS_GAIN_MIN, JS_GAIN_MAX)``, then to
    [0.1, 1]; the throttle axis is scaled by ``gain * JS_THR_GAIN`` on top.
    (With JS_NUM_GAINS > 1 and a default outside [min, max] ArduSub starts
    at another step; the link does not press the gain buttons.)
    """
    if not all(k in values and math.isfinite(values[k]) for k in PILOT_GAIN_PARAMS):
        return None
    lo, hi = values["JS_GAIN_MIN"], values["JS_GAIN_MAX"]
    gain = min(1.0, max(0.1, min(hi, max(lo, values["JS_GAIN_DEFAULT"]))))
    try:
        return codec.PilotGains(gain=gain, throttle_gain=values["JS_THR_GAIN"])
    except ValueError:
        return None


class RateMeter:
    """Arrival rates of named messages over the last ``window`` arrivals (thread-confined)."""

    def __init__(self, names: Iterable[str], window: int = 64) -> None:
        self._window = window
        self._arrivals: dict[str, deque[float]] = {n: deque(maxlen=window) for n in names}

    def add(self, name: str) -> None:
        """Watch one more message (no-op if watched already)."""
        self._arrivals.setdefault(name, deque(maxlen=self._window))

    def note(self, name: str, now_s: float) -> None:
        """Count one arrival of ``name`` (ignored if not watched)."""
        q = self._arrivals.get(name)
        if q is not None:
            q.append(now_s)

    def rates_hz(self, now_s: float, max_gap_s: float = 2.0) -> dict[str, float]:
        """{name: Hz}; 0 for a message that stopped (none for ``max_gap_s``) or never came."""
        out = {}
        for name, q in self._arrivals.items():
            times = list(q)
            if len(times) < 2 or now_s - times[-1] >= max_gap_s:
                out[name] = 0.0
            else:
                out[name] = (len(times) - 1) / max(times[-1] - times[0], 1e-9)
        return out
