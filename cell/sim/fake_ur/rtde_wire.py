"""The RTDE wire format (port 30004) as the ur_rtde client speaks it: headers, commands, field types.

Big-endian throughout. A message is ``uint16 size`` (header included) · ``uint8 command`` · payload.
Field types are looked up by variable name, exactly as the controller does: the client decodes data
packages with its own static type table, so a field packed with any other type misparses.
See ../shared/notes/ur_rtde_protocol.md for where these facts come from.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Sequence

HEADER = struct.Struct(">HB")

REQUEST_PROTOCOL_VERSION = 86  # 'V'
GET_URCONTROL_VERSION = 118  # 'v'
TEXT_MESSAGE = 77  # 'M'
DATA_PACKAGE = 85  # 'U'
SETUP_OUTPUTS = 79  # 'O'
SETUP_INPUTS = 73  # 'I'
START = 83  # 'S'
PAUSE = 80  # 'P'

#: struct format of each RTDE type (after the recipe id byte of a data package).
TYPE_FORMATS = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}

_OUTPUT_EXACT = {
    # doubles
    **{n: "DOUBLE" for n in (
        "timestamp", "actual_execution_time", "speed_scaling", "target_speed_fraction", "actual_momentum",
        "actual_main_voltage", "actual_robot_voltage", "actual_robot_current", "standard_analog_input0",
        "standard_analog_input1", "standard_analog_output0", "standard_analog_output1", "io_current",
        "tool_analog_input0", "tool_analog_input1", "tool_output_current", "tool_temperature", "payload",
        "joint_position_deviation_ratio", "collision_detection_ratio", "actual_robot_energy_consumed",
        "actual_robot_braking_energy_dissipated")},
    # 6-vectors of doubles
    **{n: "VECTOR6D" for n in (
        "target_q", "target_qd", "target_qdd", "target_current", "target_moment", "actual_q", "actual_qd",
        "actual_qdd", "actual_current", "actual_current_as_torque", "actual_moment", "joint_control_output",
        "actual_TCP_pose", "actual_TCP_speed", "actual_TCP_force", "target_TCP_pose", "target_TCP_speed",
        "joint_temperatures", "actual_joint_voltage", "ft_raw_wrench", "payload_inertia", "tcp_offset",
        "actual_current_window", "target_current_window")},
    # 3-vectors: only these
    **{n: "VECTOR3D" for n in ("actual_tool_accelerometer", "payload_cog", "elbow_position", "elbow_velocity")},
    "actual_digital_input_bits": "UINT64",
    "actual_digital_output_bits": "UINT64",
    **{n: "UINT32" for n in (
        "runtime_state", "robot_status_bits", "safety_status_bits", "output_bit_registers0_to_31",
        "output_bit_registers32_to_63", "analog_io_types", "tool_analog_input_types", "tool_mode",
        "euromap67_input_bits", "euromap67_output_bits", "script_control_line")},
    **{n: "INT32" for n in ("robot_mode", "safety_mode", "safety_status", "tool_output_voltage")},
    **{n: "UINT8" for n in ("tool_output_mode", "tool_digital_output0_mode", "tool_digital_output1_mode")},
    "joint_mode": "VECTOR6INT32",
}

_INPUT_EXACT = {
    **{n: "UINT8" for n in (
        "standard_digital_output_mask", "standard_digital_output", "configurable_digital_output_mask",
        "configurable_digital_output", "tool_digital_output_mask", "tool_digital_output",
        "standard_analog_output_mask", "standard_analog_output_type")},
    "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE",
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
    "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
    "external_force_torque": "VECTOR6D",
}

_REGISTER = re.compile(r"^(input|output)_(int|double|bit)_register_(\d+)$")
_REGISTER_TYPES = {"int": "INT32", "double": "DOUBLE", "bit": "BOOL"}


def _register_type(name: str, direction: str) -> str | None:
    m = _REGISTER.match(name)
    if m is None or m.group(1) != direction:
        return None
    index = int(m.group(3))
    limit = 128 if m.group(2) == "bit" else 48
    return _REGISTER_TYPES[m.group(2)] if index < limit else None


def output_type(name: str) -> str | None:
    """RTDE type of a controller output variable, None when the controller has no such output."""
    return _OUTPUT_EXACT.get(name) or _register_type(name, "output")


def input_type(name: str) -> str | None:
    """RTDE type of a controller input variable, None when it has no such input."""
    return _INPUT_EXACT.get(name) or _register_type(name, "input")


def message(command: int, payload: bytes = b"") -> bytes:
    """One framed RTDE message."""
    return HEADER.pack(HEADER.size + len(payload), command) + payload


def parse_names(payload: bytes) -> list[str]:
    """A comma-separated name list as the client sends it (with a trailing comma: the empty name is dropped)."""
    return [n for n in payload.decode("ascii", "replace").split(",") if n]


def recipe_format(types: Sequence[str]) -> struct.Struct:
    """struct for the fields of a data package with these types (recipe id byte first)."""
    return struct.Struct(">B" + "".join(TYPE_FORMATS[t] for t in types))


def pack_values(fmt: struct.Struct, recipe_id: int, types: Sequence[str], values: Sequence) -> bytes:
    """Flatten vector values and pack a data package payload."""
    flat: list = [recipe_id]
    for t, v in zip(types, values):
        if t.startswith("VECTOR"):
            flat.extend(v)
        else:
            flat.append(v)
    return fmt.pack(*flat)


def unpack_values(fmt: struct.Struct, types: Sequence[str], payload: bytes) -> list:
    """Inverse of `pack_values` (without the recipe id): one value (or tuple) per field."""
    flat = fmt.unpack(payload)[1:]
    out, i = [], 0
    for t in types:
        n = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}.get(t, 1)
        out.append(flat[i] if n == 1 else tuple(flat[i:i + n]))
        i += n
    return out
