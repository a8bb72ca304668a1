"""Helpers of the recording tests: the installed ``record`` executable, reading bags back."""

from __future__ import annotations

import functools
import signal
import subprocess
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import yaml

from airmotor_sim.harness.processes import installed_executable, stop_process_group


def start_recorder(*args: str, cwd: Path) -> subprocess.Popen:
    """Start the installed ``record`` in its own process group."""
    return subprocess.Popen([str(installed_executable('record')), *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


#: Stop a recorder (rc, out, err); a recorder drains its queues, so allow 20 s.
stop_process = functools.partial(stop_process_group, timeout=20.0)


@dataclass
class Stopped:
    """How a process ended: exit code and output (filled in when it has stopped)."""

    code: int | None = None
    out: str = ''
    err: str = ''


@contextmanager
def recorder_running(*args: str, cwd: Path,
                     stop_signal: int = signal.SIGINT) -> Iterator[Stopped]:
    """Run the installed ``record`` for the ``with`` block, then stop it with ``stop_signal``.

    The yielded :class:`Stopped` holds the exit code and output after the block. If the
    block fails, the recorder's stderr is added to the error.
    """
    proc = start_recorder(*args, cwd=cwd)
    stopped = Stopped()
    try:
        yield stopped
    except Exception as exc:
        _, _, err = stop_process(proc, signal.SIGINT)
        raise AssertionError(f'{exc}\n--- recorder stderr ---\n{err}') from exc
    stopped.code, stopped.out, stopped.err = stop_process(proc, stop_signal)


def wait_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``condition`` until it holds; fail the test naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout:g} s waiting for {what}')
        time.sleep(0.02)


def read_bag(path: Path) -> dict[str, dict]:
    """Read every message of a bag: topic -> {'type', 'stamps' (ns), 'messages'}."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    topics: dict[str, dict] = {}
    with Reader(path) as reader:
        for connection in reader.connections:
            topics[connection.topic] = {'type': connection.msgtype, 'stamps': [],
                                        'messages': []}
        for connection, stamp, raw in reader.messages():
            entry = topics[connection.topic]
            entry['stamps'].append(stamp)
            entry['messages'].append(typestore.deserialize_cdr(raw, connection.msgtype))
    return topics


def read_metadata(path: Path) -> dict:
    """Return ``rosbag2_bagfile_information`` of ``path/metadata.yaml``, QoS strings parsed."""
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    for topic in info['topics_with_message_count']:
        meta = topic['topic_metadata']
        meta['offered_qos_profiles'] = yaml.safe_load(meta['offered_qos_profiles']) or []
    return info


def write_bag(path: Path, topic: str, msgtype: str, messages: list) -> Path:
    """Write a real MCAP rosbag2 bag (rosbags' writer) with ``messages`` on one topic,
    0.1 s apart; for example rosbag2's own test bag ``talker``: std_msgs/String on /topic."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(topic, msgtype, typestore=store)
        for index, message in enumerate(messages):
            writer.write(connection, 10**9 + index * 10**8, store.serialize_cdr(message, msgtype))
    return path


def talker_messages(count: int = 10) -> list:
    """The messages of rosbag2's talker demo (std_msgs/msg/String)."""
    from rosbags.typesys import Stores, get_typestore

    string = get_typestore(Stores.ROS2_JAZZY).types['std_msgs/msg/String']
    return [string(data=f'Hello World: {i}') for i in range(count)]
