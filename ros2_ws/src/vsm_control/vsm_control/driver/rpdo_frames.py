"""The cyclic RPDO of one drive as a preallocated frame the cycle fills in place every period.

RemoteDrive.encode_rpdo builds a dict, a list, a bytes object and then a can.Message per frame;
at 5 drives and 500 Hz that is most of what the cycle allocates. Here the frame, its data
buffer and the value list exist once; each cycle packs controlword, target position [counts] and
target torque [per mille] (in the mapping's order, vsm_control.canbus.pdo.PdoLayout) into the
same bytearray with struct.pack_into and sends the same frame. Reusing the frame is safe with
python-can's interfaces: send() copies (virtual: Frame.__deepcopy__) or serialises it
(socketcan, remote) before it returns, as RigBus.send_sync does with its prebuilt SYNC frame.
"""
from __future__ import annotations

import math
import struct

from vsm_control.canbus import cia402
from vsm_control.canbus.network import Frame
from vsm_control.canbus.scaling import INT16_RANGE, INT32_RANGE, to_counts


class RpdoFrame:
    """Controlword + targets of one drive's cyclic RPDO (`layout`: its PdoLayout)."""

    def __init__(self, layout, position_scale: float, force_scale: float | None):
        self.layout = layout
        self.frame = Frame(arbitration_id=layout.cob_id, is_extended_id=False, data=bytearray(layout.dlc))
        self._struct = struct.Struct("<" + "".join(o.code for o in layout.objects))
        self._values = [0] * len(layout.objects)
        at = {o.index: i for i, o in enumerate(layout.objects)}
        self._cw_at = at[cia402.CONTROLWORD]
        self._pos_at = at[cia402.TARGET_POSITION]
        self._torque_at = at.get(cia402.TARGET_TORQUE)
        self._position_scale = position_scale
        self._force_scale = force_scale if self._torque_at is not None else None

    def fill(self, controlword: int, setpoint: float, force_setpoint: float) -> Frame:
        """Pack into the frame: position setpoint [m] and force setpoint [N] rounded to counts.
        Raises ScalingError (vsm_control.canbus.scaling) when a target does not fit its object."""
        values = self._values
        counts = round(setpoint / self._position_scale) if math.isfinite(setpoint) else None
        if counts is None or not INT32_RANGE[0] <= counts <= INT32_RANGE[1]:
            to_counts(setpoint, self._position_scale)          # raises with the reason
        values[self._cw_at] = controlword
        values[self._pos_at] = counts
        if self._torque_at is not None:
            torque = 0
            if self._force_scale:
                torque = round(force_setpoint / self._force_scale) if math.isfinite(force_setpoint) else None
                if torque is None or not INT16_RANGE[0] <= torque <= INT16_RANGE[1]:
                    to_counts(force_setpoint, self._force_scale, INT16_RANGE)
            values[self._torque_at] = torque
        self._struct.pack_into(self.frame.data, 0, *values)
        return self.frame
