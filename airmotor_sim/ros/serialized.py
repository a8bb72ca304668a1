"""Messages of a fixed layout published serialized: numbers written into a template.

``Publisher.publish`` of a Python message converts it to its C structure and the RMW
then serializes that: about 40 % of publishing a JointState and two FluidPressures at
each batched tick of ``motor_node`` on this kind of machine (docs/performance.md). The
node's output messages change only in fixed-size numeric fields (the stamp, the joint's
position, velocity and effort, a pressure and its variance): their serialized form is
the same bytes but for those fields. :class:`SerializedTemplate` serializes the message
once with rclpy's serializer (the RMW's own, the one ``publish`` of bytes hands them
to), finds where each numeric field lies in it, and then writes new values there;
``Publisher.publish`` sends the bytes as they are (``publish_raw``). Subscribers,
recorders and the graph see an ordinary message of the publisher's type.
"""

from __future__ import annotations

import re
import struct
from copy import deepcopy
from typing import Any, Sequence

from rclpy.serialization import deserialize_message, serialize_message

#: struct codes of the numeric field types a template can write (ROS IDL type names):
#: four bytes or more, so that a field can be told from the other bytes by its value.
_CODES = {'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q', 'float': 'f',
          'double': 'd'}
#: The most fields a template writes (each is marked with a value of its own).
MAX_FIELDS = 16
#: One step of a field path: an attribute, optionally indexed (``position[0]``).
_STEP = re.compile(r'([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$')


def _resolve(message: Any, path: str) -> tuple[Any, str, int | None, str]:
    """Return (object holding the field, attribute, index or None, ROS element type)."""
    holder, steps = message, path.split('.')
    for position, step in enumerate(steps):
        match = _STEP.match(step)
        types = getattr(holder, 'get_fields_and_field_types', None)
        if match is None or types is None or match.group(1) not in types():
            raise ValueError(f'{path!r}: no field {step!r} in {type(holder).__name__}')
        name, index = match.group(1), match.group(2)
        type_name = types()[name]
        if position < len(steps) - 1:
            if index is not None:
                raise ValueError(f'{path!r}: only the last step may be indexed')
            holder = getattr(holder, name)
            continue
        if index is not None:
            element = re.fullmatch(r'sequence<(\w+)(?:, \d+)?>|(\w+)\[\d+\]', type_name)
            if element is None:
                raise ValueError(f'{path!r}: {name} ({type_name}) is not a sequence or array')
            type_name = element.group(1) or element.group(2)
            if int(index) >= len(getattr(holder, name)):
                raise ValueError(f'{path!r}: {name} has {len(getattr(holder, name))} '
                                 'elements in the template')
        if type_name not in _CODES:
            raise ValueError(f'{path!r}: {type_name} is not a fixed-size number')
        return holder, name, None if index is None else int(index), type_name
    raise ValueError(f'{path!r}: empty field path')


def _assign(message: Any, path: str, value: float | int) -> None:
    holder, name, index, _ = _resolve(message, path)
    if index is None:
        setattr(holder, name, value)
    else:
        getattr(holder, name)[index] = value


def _sentinel(code: str, order: str, k: int) -> tuple[float | int, bytes]:
    """Return the value marking field ``k`` of type ``code``, and its serialized bytes.

    Big endian, the bytes are 0x3F, 0x70 + k and a fixed pattern: a finite float (an
    exponent near 0), a positive integer, different for each field.
    """
    raw = bytes([0x3F, 0x70 + k, 0xC3, 0x96, 0x69, 0x5A, 0xA5, 0x3C])[:struct.calcsize(code)]
    value = struct.unpack('>' + code, raw)[0]
    return value, struct.pack(order + code, value)


class SerializedTemplate:
    """A message serialized once; :meth:`pack` writes new numbers into a copy of it.

    Parameters
    ----------
    message : ROS message
        The template: every field not named in ``fields`` keeps its value here.
    fields : sequence of str
        The numeric fields :meth:`pack` writes, in its argument order: attribute paths,
        the last step optionally indexed (``'header.stamp.sec'``, ``'position[0]'``).

    Raises
    ------
    ValueError
        If a path names no fixed-size numeric field, a field cannot be located in the
        serialized message, or the bytes it writes do not deserialize to the message with
        those values.
    """

    def __init__(self, message: Any, fields: Sequence[str]) -> None:
        self.message_type = type(message)
        self.fields = tuple(fields)
        if len(self.fields) > MAX_FIELDS:
            raise ValueError(f'{len(self.fields)} fields: a template writes at most {MAX_FIELDS}')
        message = deepcopy(message)
        types = [_resolve(message, path)[3] for path in self.fields]
        serialized = serialize_message(message)
        # The RTPS encapsulation identifier: its low bit is set for little endian.
        order = '<' if serialized[1] & 1 else '>'
        self._structs = [struct.Struct(order + _CODES[t]) for t in types]
        marked = deepcopy(message)
        patterns = []
        for k, (path, type_name) in enumerate(zip(self.fields, types)):
            value, raw = _sentinel(_CODES[type_name], order, k)
            _assign(marked, path, value)
            patterns.append(raw)
        marked_bytes = serialize_message(marked)
        self._offsets = []
        for path, raw in zip(self.fields, patterns):
            offset = marked_bytes.find(raw)
            if offset < 0 or marked_bytes.find(raw, offset + 1) >= 0:
                raise ValueError(f'{path!r}: not found exactly once in the serialized '
                                 f'{self.message_type.__name__}')
            self._offsets.append(offset)
        self._buffer = bytearray(serialized)
        self._check(message)

    def _check(self, message: Any) -> None:
        values = []
        for k, s in enumerate(self._structs):
            code = s.format[-1]
            value = (k + 1.25) * (-1) ** k if code in 'fd' else 17 + k
            values.append(value)
        for path, value in zip(self.fields, values):
            _assign(message, path, value)
        # Compared as messages: the serializer need not write its padding bytes alike.
        if deserialize_message(self.pack(*values), self.message_type) != message:
            raise ValueError(f'a {self.message_type.__name__} with new values in '
                             f'{", ".join(self.fields)} does not deserialize from the bytes '
                             'the template writes')

    def pack(self, *values: float | int) -> bytes:
        """Return the serialized message with ``values`` in the fields, in their order.

        Parameters
        ----------
        *values : float or int
            One per field of ``fields``, of its type's range (``struct.error`` if not).

        Raises
        ------
        TypeError
            If there are not as many values as fields.

        Returns
        -------
        bytes
            What ``Publisher.publish`` sends as it is.
        """
        if len(values) != len(self._structs):
            raise TypeError(f'{len(values)} values for {len(self._structs)} fields')
        buffer = self._buffer
        for s, offset, value in zip(self._structs, self._offsets, values):
            s.pack_into(buffer, offset, value)
        return bytes(buffer)
