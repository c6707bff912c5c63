"""What crosses module boundaries, named: the bottom layer every package may import.

* :mod:`.body_state`: BodyState, the estimator's 13-vector and its named slices.
* :mod:`.gait_rhythm`: GaitRhythm / LegRhythm (the scheduler's output) and the namedview
  of its logged vector form.
* :mod:`.station_ports`: StationPorts, the port names a station and the controller share,
  and the fields of the station's ``station_status``.
* :mod:`.status`: the controller systems' status vectors as Drake ``namedview`` s, and
  :func:`column` to read a logged field by name.

Nothing here imports another smartgait package but :mod:`smartgait.geometry`.
"""

from smartgait.messages.body_state import (
    ANGULAR_VELOCITY,
    BODY_STATE_SIZE,
    LINEAR_VELOCITY,
    ORIENTATION,
    POSITION,
    BodyState,
)
from smartgait.messages.gait_rhythm import (
    RHYTHM_COUNTERS,
    GaitRhythm,
    LegRhythm,
    rhythm_vector_view,
)
from smartgait.messages.station_ports import (
    MEASURED_QUANTITIES,
    STATION_STATUS_FIELDS,
    StationPorts,
    StationStatus,
    measured_sizes,
)
from smartgait.messages.status import (
    AdaptorStatus,
    StandUpStatus,
    SupervisorStatus,
    WbcStatus,
    column,
    columns,
)

__all__ = [
    "AdaptorStatus",
    "ANGULAR_VELOCITY",
    "BODY_STATE_SIZE",
    "LINEAR_VELOCITY",
    "ORIENTATION",
    "POSITION",
    "MEASURED_QUANTITIES",
    "STATION_STATUS_FIELDS",
    "measured_sizes",
    "BodyState",
    "GaitRhythm",
    "LegRhythm",
    "StandUpStatus",
    "StationPorts",
    "StationStatus",
    "SupervisorStatus",
    "WbcStatus",
    "column",
    "columns",
    "rhythm_vector_view",
    "RHYTHM_COUNTERS",
]
