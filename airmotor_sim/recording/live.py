"""The ROS-free part of ``live_view``: its parameters, and ROS messages as JSON for Foxglove.

``live_view`` (:mod:`airmotor_sim.ros.live_view`) serves ROS topics to the Foxglove app
over the Foxglove WebSocket protocol (the foxglove-sdk package, an optional dependency).
Each topic is one channel with message encoding ``json`` and a JSON Schema (schema
encoding ``jsonschema``, schema name the ROS type such as ``sensor_msgs/msg/JointState``)
derived from the ROS 2 Jazzy message definition in rosbags' type store. A message is the
JSON object of its ROS fields under their ROS names, nested messages as objects
(``header.stamp.sec``/``nanosec``), arrays as arrays; so a Foxglove message path of a
live topic is the same as of that topic in a recorded bag (``/joint_states.velocity[0]``),
and the shipped layouts (``layouts/``) serve both. JSON has no NaN or infinity: a
non-finite float is sent as ``null`` (motor_node never publishes one; another publisher
on a viewed topic may). Each message is logged at its header stamp where it has a
header with a non-zero stamp, else at its receive time on the node clock.

No rclpy and no foxglove here: the node hands this module the CDR bytes it received.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np
from rosbags.typesys.store import Typestore

from airmotor_sim.config_schema import ConfigTable, ParameterError, ParamSpec, specs_table
from airmotor_sim.interfaces import TOPIC_TYPES

#: The foxglove-sdk release live_view is tested with (requirements.txt pins the same).
FOXGLOVE_SDK = 'foxglove-sdk==0.30.3'
#: What live_view says, and exits 1 with, when foxglove-sdk is not installed.
FOXGLOVE_MISSING = ('live_view needs the Python package foxglove-sdk, which is not installed: '
                    f'pip install {FOXGLOVE_SDK}')
#: The WebSocket subprotocol foxglove-sdk's server speaks (and a client must request):
#: the Foxglove WebSocket protocol under its current name.
SUBPROTOCOL = 'foxglove.sdk.v1'
#: The same protocol under its former name, the one Lichtblick and older Foxglove apps
#: ask for; live_view takes it too (:mod:`airmotor_sim.recording.subprotocol_front`).
FORMER_SUBPROTOCOL = 'foxglove.websocket.v1'

#: Node name of live_view.
NODE_NAME = 'live_view'

#: Specification of live_view's parameters (read at start-up).
LIVE_VIEW_SPECS: dict[str, ParamSpec] = specs_table(
    ParamSpec('host', str, '', 'address the WebSocket server listens on (0.0.0.0: every '
              'interface)', read_only=True),
    ParamSpec('port', int, '', 'TCP port of the WebSocket server (0: any free port, logged)',
              low=0, high=65535, read_only=True),
    ParamSpec('topics', list, '', 'topics to serve, relative names resolved in the node '
              "namespace as for any node (default: motor_node's and speed_controller's)",
              read_only=True),
)


@dataclass(frozen=True)
class LiveViewConfig(ConfigTable):
    """Settings of ``live_view``; see :data:`LIVE_VIEW_SPECS`."""

    SPECS: ClassVar[Mapping[str, ParamSpec]] = LIVE_VIEW_SPECS

    host: str = '127.0.0.1'
    port: int = 8765
    topics: tuple[str, ...] = tuple(TOPIC_TYPES)

    def check_relations(self) -> None:
        """Refuse an empty topic list.

        Raises
        ------
        ParameterError
            If ``topics`` is empty.
        """
        if not self.topics:
            raise ParameterError('topics', list(self.topics), 'must name at least one topic')


_INTEGERS = {'byte': (0, 255), 'char': (0, 255), 'uint8': (0, 255), 'int8': (-128, 127),
             'uint16': (0, 65535), 'int16': (-32768, 32767), 'uint32': (0, 2 ** 32 - 1),
             'int32': (-2 ** 31, 2 ** 31 - 1), 'uint64': (0, 2 ** 64 - 1),
             'int64': (-2 ** 63, 2 ** 63 - 1)}
# rosbags' node types of a field definition.
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4


def json_schema(msgtype: str, typestore: Typestore) -> dict[str, Any]:
    """Return the JSON Schema of the JSON form of a ROS message type.

    Parameters
    ----------
    msgtype : str
        The type, ``package/msg/Name``.
    typestore : Typestore
        Where its definition is (rosbags' ROS 2 Jazzy store).

    Returns
    -------
    dict
        An object schema titled ``msgtype``, one property per field in the message's
        order, nested types inline: floats are numbers, integers integers with their
        range, bool booleans, strings strings, arrays and sequences arrays (a fixed
        length as minItems = maxItems, a bound as maxItems).

    Raises
    ------
    KeyError
        If the store has no such type.
    """
    _constants, fields = typestore.fielddefs[msgtype]
    return {'title': msgtype, 'type': 'object',
            'properties': {name: _field_schema(field, typestore) for name, field in fields}}


def _field_schema(field: tuple[int, Any], typestore: Typestore) -> dict[str, Any]:
    node, detail = field
    if node == _NAME:
        return json_schema(detail, typestore)
    if node in (_ARRAY, _SEQUENCE):
        subtype, length = detail
        schema = {'type': 'array', 'items': _field_schema(subtype, typestore)}
        if node == _ARRAY:
            schema.update(minItems=length, maxItems=length)
        elif length:
            schema['maxItems'] = length
        return schema
    base, _bound = detail
    if base in _INTEGERS:
        low, high = _INTEGERS[base]
        return {'type': 'integer', 'minimum': low, 'maximum': high}
    if base in ('float32', 'float64'):
        return {'type': 'number'}
    if base == 'bool':
        return {'type': 'boolean'}
    return {'type': 'string'}


def message_to_json(message: Any, typestore: Typestore) -> dict[str, Any]:
    """Return the JSON form of a message deserialised by rosbags (``deserialize_cdr``).

    Parameters
    ----------
    message : object
        The message (its type in ``message.__msgtype__``).
    typestore : Typestore
        The store that deserialised it.

    Returns
    -------
    dict
        The fields of the type's definition (not its constants) under their ROS names,
        as :func:`json_schema` describes them; a non-finite float is None (JSON null).
    """
    _constants, fields = typestore.fielddefs[message.__msgtype__]
    return {name: _json_value(getattr(message, name), typestore) for name, _field in fields}


def _json_value(value: Any, typestore: Typestore) -> Any:
    if hasattr(value, '__msgtype__'):
        return message_to_json(value, typestore)
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (list, tuple)):
        return [_json_value(item, typestore) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def log_time(message: Any, receive_time_ns: int) -> int:
    """Return the time in ns to log a message at: its header stamp, else its receive time.

    Parameters
    ----------
    message : object
        The message deserialised by rosbags.
    receive_time_ns : int
        When it was received, on the node clock.

    Returns
    -------
    int
        ``header.stamp`` in ns if the message has a header with a non-zero stamp (the
        time the sample describes, as the motor stamps it), else ``receive_time_ns``.
    """
    header = getattr(message, 'header', None)
    stamp = getattr(header, 'stamp', None)
    if stamp is None:
        return receive_time_ns
    stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    return stamp_ns if stamp_ns > 0 else receive_time_ns
