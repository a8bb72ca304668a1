"""rosbag2 bags without rosbag2: the topic plan, QoS choice and bag writer of ``record``.

No rclpy here: the recorder node (:mod:`airmotor_sim.ros.recorder_node`) hands this module topic
names, QoS values and serialized (CDR) messages; the ``rosbags`` library writes them as a
rosbag2 bag with MCAP storage that ``ros2 bag info``/``ros2 bag play``, Foxglove and
PlotJuggler open.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path
from typing import Callable, Iterator, NamedTuple, Sequence

import yaml

from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter, decompress, get_qos
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from airmotor_sim.interfaces import TOPIC_TYPES

#: Metadata version written. Jazzy's rosbag2 reads up to version 8, which stores each
#: topic's offered QoS profiles as a YAML string; version 9 (a YAML list) is newer than
#: Jazzy and its reader would reject the list.
BAG_VERSION = 8

#: The ROS distribution of the messages and of the nodes that made them, for
#: ``ros_distro`` of the metadata (rosbags writes its own name there).
ROS_DISTRO = 'jazzy'

#: History depth of the recorder's subscriptions: deep enough to hold a few seconds of
#: every topic if writing falls behind on a loaded machine (depth does not affect QoS
#: compatibility).
SUBSCRIPTION_DEPTH = 1000

_INFINITE = QosTime(9223372036, 854775807)  # RMW_DURATION_INFINITE


class BagExistsError(Exception):
    """The output path exists and may not be replaced."""


class UnknownTypeError(KeyError):
    """A message type that the bag's type store has no definition for."""

    def __str__(self) -> str:
        return f'message type {self.args[0]!r} is not in the ROS 2 Jazzy type store'


class TopicPlan(NamedTuple):
    """One topic to record.

    Attributes
    ----------
    name : str
        Fully qualified topic name.
    msgtype : str or None
        Message type such as ``std_msgs/msg/Float64``; None when it has to be discovered
        from the ROS graph.
    """

    name: str
    msgtype: str | None


def plan_topics(requested: Sequence[str] | None,
                resolve: Callable[[str], str]) -> list[TopicPlan]:
    """Return the topics to record, resolved, without duplicates, in the given order.

    Parameters
    ----------
    requested : sequence of str or None
        Topic names as given on the command line; None or empty for :data:`TOPIC_TYPES`.
    resolve : callable
        Maps a topic name to its fully qualified name (the node's expansion and
        remapping, ``Node.resolve_topic_name``); it raises for an invalid name.

    Returns
    -------
    list of TopicPlan
        Each topic with its type if it is one of the defaults, else None.

    Raises
    ------
    ValueError
        For an empty topic name.
    """
    names = list(requested) if requested else list(TOPIC_TYPES)
    known = {resolve(name): msgtype for name, msgtype in TOPIC_TYPES.items()}
    plan: list[TopicPlan] = []
    seen: set[str] = set()
    for name in names:
        if not name.strip():
            raise ValueError('empty topic name')
        full = resolve(name)
        if full not in seen:
            seen.add(full)
            plan.append(TopicPlan(full, known.get(full)))
    return plan


def requested_qos(offers: Sequence[Qos]) -> Qos:
    """Return the QoS to subscribe with so that every offered profile matches.

    Reliable unless a publisher offers best effort; transient local only if every
    publisher offers it (so latched samples are recorded), else volatile. This is the
    rule of ``ros2 bag record``; with no offers known yet it gives reliable/volatile,
    which matches the ROS default publisher profile (reliable, volatile, depth 10).

    Parameters
    ----------
    offers : sequence of Qos
        QoS profiles offered by the topic's publishers (may be empty).

    Returns
    -------
    Qos
        Keep-last profile of depth :data:`SUBSCRIPTION_DEPTH`.
    """
    best_effort = any(q.reliability == QosReliability.BEST_EFFORT for q in offers)
    latched = bool(offers) and all(q.durability == QosDurability.TRANSIENT_LOCAL
                                   for q in offers)
    return Qos(QosHistory.KEEP_LAST, SUBSCRIPTION_DEPTH,
               QosReliability.BEST_EFFORT if best_effort else QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


def incompatibility(requested: Qos, offered: Qos) -> str | None:
    """Return why a subscription with ``requested`` cannot match ``offered``, or None.

    Only reliability and durability are checked: the recorder requests no deadline and
    automatic liveliness with infinite lease, which every offer satisfies.
    """
    if (requested.reliability == QosReliability.RELIABLE
            and offered.reliability == QosReliability.BEST_EFFORT):
        return 'the publisher is best effort, the subscription reliable'
    if (requested.durability == QosDurability.TRANSIENT_LOCAL
            and offered.durability == QosDurability.VOLATILE):
        return 'the publisher is volatile, the subscription transient local'
    return None


def duration_to_qos_time(nanoseconds: int) -> QosTime:
    """Split a QoS duration in ns into (sec, nsec) as rosbag2 writes it."""
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    return QosTime(sec, nsec)


def _is_bag_like(path: Path) -> bool:
    return all(entry.is_file() and (entry.name == 'metadata.yaml'
                                    or entry.suffix in ('.mcap', '.db3'))
               for entry in path.iterdir())


def prepare_output(path: Path, overwrite: bool) -> None:
    """Make sure ``path`` does not exist, removing an old bag there if allowed.

    Parameters
    ----------
    path : Path
        Bag directory to be created.
    overwrite : bool
        Remove an existing bag (a directory holding only ``metadata.yaml`` and
        ``.mcap``/``.db3`` files) or an empty directory at ``path``.

    Raises
    ------
    BagExistsError
        If ``path`` exists and ``overwrite`` is false, or it is not a bag or empty
        directory (never removed, whatever ``overwrite`` says).
    """
    if not path.exists() and not path.is_symlink():
        return
    if not overwrite:
        raise BagExistsError(f"output '{path}' already exists; "
                             'choose another -o or pass --overwrite to replace it')
    if path.is_symlink() or not path.is_dir() or not _is_bag_like(path):
        raise BagExistsError(f"output '{path}' exists and is not a rosbag2 bag directory; "
                             'not removing it, even with --overwrite')
    shutil.rmtree(path)


def _with_distro(metadata_text: str, section: str | None = None) -> str:
    """Return rosbag2 metadata YAML with ``ros_distro`` set to :data:`ROS_DISTRO`."""
    metadata = yaml.safe_load(metadata_text)
    (metadata[section] if section else metadata)['ros_distro'] = ROS_DISTRO
    return yaml.safe_dump(metadata, default_flow_style=False, sort_keys=False)


class _JazzyMcapStorage(McapWriter):
    """rosbags' MCAP storage writer with rosbag2's file name and distribution.

    rosbag2 names the first (here the only) file of a bag ``<bag>_0.mcap``; rosbags
    names it ``<bag>.mcap``. The file, just created in the new bag directory, is renamed
    before anything refers to its name. The rosbag2 metadata record that ends the file
    gets ``ros_distro: jazzy`` like ``metadata.yaml``.
    """

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self.path = self.path.rename(path / f'{path.name}_0.mcap')

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _with_distro(metadata).strip())


class _JazzyWriter(Writer):
    """rosbags' bag writer, writing what ROS 2 Jazzy's rosbag2 writes (see above)."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _JazzyMcapStorage}

    def close(self) -> None:
        super().close()
        self.metapath.write_text(_with_distro(self.metapath.read_text(),
                                              'rosbag2_bagfile_information'))


class BagWriter:
    """A rosbag2 bag being written: MCAP storage, metadata version :data:`BAG_VERSION`.

    Topics are added with their type and the QoS profiles their publishers offer; each
    message is written as the CDR bytes received, with a receive time stamp in ns.
    :meth:`close` writes the MCAP summary and ``metadata.yaml``; a bag whose writer was
    never closed (process killed) has neither, and holds only the chunks written by
    :meth:`flush` (rosbags keeps up to 1 MiB of messages in memory otherwise):
    :func:`recover` copies them into a bag that readers open.

    Parameters
    ----------
    path : str or Path
        Bag directory to create; it holds ``<name>_0.mcap`` and ``metadata.yaml``
        (``ros_distro: jazzy``), as rosbag2 writes them.
    overwrite : bool
        Replace an existing bag at ``path`` (see :func:`prepare_output`).
    typestore : Typestore, optional
        Message definitions; the ROS 2 Jazzy store by default.

    Raises
    ------
    BagExistsError
        If ``path`` exists and may not be replaced.
    """

    def __init__(self, path: str | Path, *, overwrite: bool = False,
                 typestore: Typestore | None = None) -> None:
        self.path = Path(path)
        prepare_output(self.path, overwrite)
        self.typestore = typestore or get_typestore(Stores.ROS2_JAZZY)
        self._writer: Writer | None = _JazzyWriter(self.path, version=BAG_VERSION,
                                                   storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def knows_type(self, msgtype: str) -> bool:
        """Return True if ``msgtype`` can be stored (its definition is in the type store)."""
        return msgtype in self.typestore.fielddefs

    def has_topic(self, topic: str) -> bool:
        """Return True if ``topic`` was added."""
        return topic in self._connections

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Add a topic (an MCAP channel with its schema) to the bag.

        Parameters
        ----------
        topic : str
            Fully qualified topic name, not yet added.
        msgtype : str
            Message type, e.g. ``sensor_msgs/msg/JointState``.
        offered_qos : sequence of Qos
            QoS profiles offered by the topic's publishers, stored in the metadata.

        Raises
        ------
        UnknownTypeError
            If the type store has no definition of ``msgtype``.
        ValueError
            If ``topic`` was added before or the bag is closed.
        """
        if self._writer is None:
            raise ValueError(f'bag {self.path} is closed')
        if topic in self._connections:
            raise ValueError(f'topic {topic} is already in the bag')
        if not self.knows_type(msgtype):
            raise UnknownTypeError(msgtype)
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore, serialization_format='cdr',
            offered_qos_profiles=list(offered_qos))
        self._counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized message of an added topic, time stamped in ns."""
        if self._writer is None:
            raise ValueError(f'bag {self.path} is closed')
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self._counts[topic] += 1

    def flush(self) -> None:
        """Write the messages so far to the file as a complete MCAP chunk, and to the OS.

        What a killed process leaves is then readable with :func:`recover` up to here.
        Uses rosbags' MCAP storage writer, which otherwise closes a chunk only at 1 MiB.
        """
        if self._writer is None:
            raise ValueError(f'bag {self.path} is closed')
        storage = self._writer.storage
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self._counts)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run."""
        return self._writer is None

    def close(self) -> None:
        """Write the MCAP summary and ``metadata.yaml``; a second call does nothing."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()


_MCAP_MAGIC = b'\x89MCAP0\r\n'
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x03, 0x04, 0x05, 0x06


def _records(data: bytes | memoryview, start: int = 0) -> Iterator[tuple[int, memoryview]]:
    """Yield ``(opcode, content)`` of the complete MCAP records in ``data`` from ``start``.

    Stops at the first record cut short (the end of a file whose writer was killed).
    """
    position = start
    while position + 9 <= len(data):
        opcode = data[position]
        (length,) = struct.unpack_from('<Q', data, position + 1)
        end = position + 9 + length
        if end > len(data):
            return
        yield opcode, memoryview(data)[position + 9:end]
        position = end


def _string(content: memoryview, offset: int) -> tuple[str, int]:
    (length,) = struct.unpack_from('<I', content, offset)
    return bytes(content[offset + 4:offset + 4 + length]).decode(), offset + 4 + length


def recover(damaged: str | Path, output: str | Path, *, overwrite: bool = False
            ) -> dict[str, int]:
    """Copy the complete chunks of a bag that was never closed into a new, closed bag.

    A recorder killed with SIGKILL leaves ``<name>.mcap`` without its summary and
    footer and no ``metadata.yaml``: neither rosbags nor ``ros2 bag`` open it. The MCAP
    records are read in file order up to the last complete chunk (the last
    :meth:`BagWriter.flush` or 1 MiB boundary); schemas, channels with their offered
    QoS and messages with their receive stamps are written to ``output``.

    Parameters
    ----------
    damaged : str or Path
        Bag directory holding one ``.mcap`` file.
    output : str or Path
        Bag directory to create.
    overwrite : bool
        Replace an existing bag at ``output``.

    Returns
    -------
    dict
        Messages recovered per topic.

    Raises
    ------
    ValueError
        If ``damaged`` does not hold exactly one file that starts as an MCAP file.
    """
    files = sorted(Path(damaged).glob('*.mcap'))
    if len(files) != 1:
        raise ValueError(f'{damaged}: expected one .mcap file, found {len(files)}')
    data = files[0].read_bytes()
    if not data.startswith(_MCAP_MAGIC):
        raise ValueError(f'{files[0]}: not an MCAP file')
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str, list[Qos]]] = {}    # topic, type, offered QoS
    with BagWriter(output, overwrite=overwrite) as bag:
        for opcode, chunk in _records(data, len(_MCAP_MAGIC)):
            if opcode != _OP_CHUNK:
                continue
            uncompressed_size, crc = struct.unpack_from('<QI', chunk, 16)
            compression, offset = _string(chunk, 28)
            (compressed_size,) = struct.unpack_from('<Q', chunk, offset)
            records = decompress(bytes(chunk[offset + 8:offset + 8 + compressed_size]),
                                 compression, uncompressed_size, crc)
            for inner, content in _records(records):
                if inner == _OP_SCHEMA:
                    (schema_id,) = struct.unpack_from('<H', content, 0)
                    schemas[schema_id], _ = _string(content, 2)
                elif inner == _OP_CHANNEL:
                    channel_id, schema_id = struct.unpack_from('<HH', content, 0)
                    topic, offset = _string(content, 4)
                    _, offset = _string(content, offset)          # message encoding
                    (length,) = struct.unpack_from('<I', content, offset)
                    metadata = bytes(content[offset + 4:offset + 4 + length])
                    channels[channel_id] = (topic, schemas[schema_id], get_qos(metadata))
                elif inner == _OP_MESSAGE:
                    channel_id, _, log_time = struct.unpack_from('<HIQ', content, 0)
                    topic, msgtype, offers = channels[channel_id]
                    if not bag.has_topic(topic):
                        bag.add_topic(topic, msgtype, offers)
                    bag.write(topic, log_time, bytes(content[22:]))
        return bag.counts
