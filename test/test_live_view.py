"""live_view: ROS topics as JSON channels of the Foxglove WebSocket protocol, and the layouts.

The conversion and the parameters without ROS; the installed executable with motor_node
and speed_controller over DDS, talked to by a WebSocket client (the ``websockets``
package) as the Foxglove app talks to it; the shipped Foxglove and PlotJuggler layouts
against the topics and the message fields they name.
"""

from __future__ import annotations

import asyncio
import importlib.metadata
import json
import math
import os
import re
import socket
import struct
import subprocess
import threading
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
import websockets
from ament_index_python.packages import get_package_share_directory
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from recording_helpers import wait_until
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.harness.processes import (
    PACKAGE,
    NodeProcess,
    installed_executable,
    shipped_config,
    stopped_afterwards,
)
from airmotor_sim.interfaces import (
    DIAGNOSTICS,
    JOINT_STATES,
    TOPIC_TYPES,
    VALVE_A_COMMAND,
    motor_status_name,
)
from airmotor_sim.recording.live import (
    FORMER_SUBPROTOCOL,
    FOXGLOVE_MISSING,
    FOXGLOVE_SDK,
    SUBPROTOCOL,
    LiveViewConfig,
    json_schema,
    log_time,
    message_to_json,
)
from airmotor_sim.recording.subprotocol_front import rewrite_request, rewrite_response
from airmotor_sim.ros.live_view import LiveView

SOURCE = Path(__file__).resolve().parents[1]
LAYOUTS = Path(get_package_share_directory(PACKAGE)) / 'layouts'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
#: The topics the layouts plot, by their names in the default namespace.
PLOTTED = {'/' + topic for topic in ('joint_states', 'speed_setpoint', 'chamber_a/pressure',
                                     'chamber_b/pressure', 'valve_a/command', 'valve_b/command')}
DEFAULT_TOPICS = {('' if name.startswith('/') else '/') + name: msgtype
                  for name, msgtype in TOPIC_TYPES.items()}


def _joint_state(velocity: float, stamp_ns: int = 1_500_000_000) -> object:
    types = TYPESTORE.types
    stamp = types['builtin_interfaces/msg/Time'](sec=stamp_ns // 10 ** 9,
                                                  nanosec=stamp_ns % 10 ** 9)
    return types['sensor_msgs/msg/JointState'](
        header=types['std_msgs/msg/Header'](stamp=stamp, frame_id=''), name=['rotor_joint'],
        position=np.array([1.25]), velocity=np.array([velocity]), effort=np.array([]))


def _through_cdr(message: object) -> object:
    """The message as live_view gets it: CDR bytes from DDS, deserialised."""
    data = TYPESTORE.serialize_cdr(message, message.__msgtype__)
    return TYPESTORE.deserialize_cdr(bytes(data), message.__msgtype__)


# The conversion ---------------------------------------------------------------------------


@pytest.mark.parametrize('msgtype', sorted(set(TOPIC_TYPES.values())))
def test_the_schema_of_each_topic_type_has_its_ros_fields(msgtype: str) -> None:
    schema = json_schema(msgtype, TYPESTORE)
    assert schema['title'] == msgtype and schema['type'] == 'object'
    assert list(schema['properties']) == [name for name, _ in TYPESTORE.fielddefs[msgtype][1]]
    json.dumps(schema, allow_nan=False)


def test_joint_state_schema_and_json_agree_and_non_finite_values_are_null() -> None:
    schema = json_schema('sensor_msgs/msg/JointState', TYPESTORE)
    stamp = schema['properties']['header']['properties']['stamp']
    assert stamp['properties']['sec']['type'] == 'integer'
    assert stamp['properties']['nanosec'] == {'type': 'integer', 'minimum': 0,
                                              'maximum': 2 ** 32 - 1}
    assert schema['properties']['velocity'] == {'type': 'array', 'items': {'type': 'number'}}
    assert schema['properties']['name'] == {'type': 'array', 'items': {'type': 'string'}}

    converted = message_to_json(_through_cdr(_joint_state(math.nan)), TYPESTORE)
    assert converted == {'header': {'stamp': {'sec': 1, 'nanosec': 500_000_000}, 'frame_id': ''},
                         'name': ['rotor_joint'], 'position': [1.25], 'velocity': [None],
                         'effort': []}
    json.dumps(converted, allow_nan=False)      # valid JSON: no NaN


def test_diagnostics_become_nested_json_without_the_constants() -> None:
    types = TYPESTORE.types
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=1, name='/air_motor: simulated air motor', message='watchdog', hardware_id='',
        values=[types['diagnostic_msgs/msg/KeyValue'](key='ticks', value='12')])
    array = types['diagnostic_msgs/msg/DiagnosticArray'](
        header=_joint_state(0.0).header, status=[status])
    converted = message_to_json(_through_cdr(array), TYPESTORE)
    assert converted['status'] == [{'level': 1, 'name': '/air_motor: simulated air motor',
                                    'message': 'watchdog', 'hardware_id': '',
                                    'values': [{'key': 'ticks', 'value': '12'}]}]
    level = json_schema('diagnostic_msgs/msg/DiagnosticArray', TYPESTORE)[
        'properties']['status']['items']['properties']['level']
    assert level == {'type': 'integer', 'minimum': 0, 'maximum': 255}


def test_messages_are_logged_at_their_header_stamp_else_at_their_receive_time() -> None:
    assert log_time(_joint_state(0.0, stamp_ns=7_000_000_123), 99) == 7_000_000_123
    assert log_time(_joint_state(0.0, stamp_ns=0), 99) == 99     # no stamp set
    data = TYPESTORE.types['std_msgs/msg/Float64'](data=0.002)
    assert log_time(data, 99) == 99
    assert message_to_json(data, TYPESTORE) == {'data': 0.002}


@pytest.mark.parametrize('values, message', [
    ({'port': 65536}, "parameter 'port' = 65536: must be an integer >= 0 and <= 65535"),
    ({'port': 80.0}, "parameter 'port' = 80.0: must be an integer"),
    ({'host': ''}, "parameter 'host' = '': must be a non-empty string"),
    ({'topics': []}, "parameter 'topics' = []: must name at least one topic"),
    ({'topics': ['joint_states', ' ']}, ("parameter 'topics' = ['joint_states', ' ']: must be "
                                         'a list of non-empty strings')),
    ({'topics': 'joint_states'}, "parameter 'topics' = 'joint_states': must be a list"),
])
def test_invalid_settings_are_refused_naming_the_parameter(values: dict, message: str) -> None:
    with pytest.raises(ParameterError) as error:
        LiveViewConfig.from_mapping(values)
    assert message in str(error.value)


def test_the_foxglove_sdk_live_view_asks_for_is_the_pinned_and_installed_one() -> None:
    pins = (SOURCE / 'requirements.txt').read_text().splitlines()
    assert FOXGLOVE_SDK in pins
    assert importlib.metadata.version('foxglove-sdk') == FOXGLOVE_SDK.split('==')[1]
    assert f'pip install {FOXGLOVE_SDK}' in FOXGLOVE_MISSING
    # and what package.xml and the README tell a ROS user to install.
    assert f'pip install {FOXGLOVE_SDK}' in (SOURCE / 'package.xml').read_text()
    assert f'pip install {FOXGLOVE_SDK}' in (SOURCE / 'README.md').read_text()


# The layouts ------------------------------------------------------------------------------


def _field_exists(schema: dict, path: list[str]) -> bool:
    """Whether a field path (``['velocity[0]']``, ``['header', 'stamp', 'sec']``) is in it."""
    for part in path:
        match = re.fullmatch(r'(\w+)((?:\[\d+\])*)', part)
        if match is None or match[1] not in schema.get('properties', {}):
            return False
        schema = schema['properties'][match[1]]
        for _index in re.findall(r'\[\d+\]', match[2]):
            if schema.get('type') != 'array':
                return False
            schema = schema['items']
    return schema.get('type') in ('number', 'integer')


def test_the_foxglove_layout_plots_fields_that_live_view_serves() -> None:
    layout = json.loads((LAYOUTS / 'airmotor.foxglove.json').read_text())
    paths = [series['value'] for config in layout['configById'].values()
             for series in config['paths']]
    topics = set()
    for path in paths:
        topic, *fields = path.split('.')
        assert topic in DEFAULT_TOPICS, path
        assert _field_exists(json_schema(DEFAULT_TOPICS[topic], TYPESTORE), fields), path
        topics.add(topic)
    assert topics == PLOTTED
    # Every panel the layout places is configured, and the other way round.
    placed = set(re.findall(r'"(Plot![^"]+)"', json.dumps(layout['layout'])))
    assert placed == set(layout['configById'])


def test_the_plotjuggler_layout_plots_fields_of_the_ros_topics() -> None:
    root = ElementTree.parse(LAYOUTS / 'airmotor.plotjuggler.xml').getroot()
    curves = [curve.get('name') for curve in root.iter('curve')]
    joint = NodeConfig().joint_name
    topics = set()
    for curve in curves:
        topic = max((t for t in DEFAULT_TOPICS if curve.startswith(t + '/')), key=len,
                    default=None)
        assert topic is not None, curve
        fields = curve[len(topic) + 1:].split('/')
        if DEFAULT_TOPICS[topic] == 'sensor_msgs/msg/JointState':
            # PlotJuggler's JointState parser names series TOPIC/JOINT/position|velocity|effort.
            assert fields[0] == joint and fields[1:] in (['position'], ['velocity'],
                                                         ['effort']), curve
        else:
            assert _field_exists(json_schema(DEFAULT_TOPICS[topic], TYPESTORE), fields), curve
        topics.add(topic)
    assert topics == PLOTTED
    (selected,) = [element.get('value') for element in root.iter('selected_topics')]
    assert set(selected.split(';')) == PLOTTED


# The executable ---------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def test_without_foxglove_sdk_live_view_says_how_to_get_it(tmp_path: Path) -> None:
    # A foxglove package first on the path that fails to import, as a missing one does.
    (tmp_path / 'foxglove').mkdir()
    (tmp_path / 'foxglove' / '__init__.py').write_text(
        "raise ModuleNotFoundError(\"No module named 'foxglove'\", name='foxglove')\n")
    env = {**os.environ, 'PYTHONPATH': f'{tmp_path}:{os.environ.get("PYTHONPATH", "")}'}
    result = subprocess.run([str(installed_executable('live_view'))], env=env,
                            capture_output=True, text=True, timeout=60.0, check=False)
    rc, out, err = result.returncode, result.stdout, result.stderr
    assert rc == 1
    lines = (out + err).strip().splitlines()
    assert len(lines) == 1 and '[ERROR]' in lines[0] and FOXGLOVE_MISSING in lines[0], out + err


@pytest.mark.parametrize('overrides, message', [
    ({'port': 70000}, "parameter 'port' = 70000: must be an integer >= 0 and <= 65535"),
    ({'topics': ['joint_states', 'a b']}, ("parameter 'topics' = ['joint_states', 'a b']: "
                                           "invalid topic name 'a b'")),
    ({'topics': ['']}, "parameter 'topics' = ['']: must be a list of non-empty strings"),
])
def test_the_node_refuses_invalid_parameters(ros_context, overrides: dict,
                                             message: str) -> None:
    with pytest.raises(ParameterError) as error:
        LiveView(context=ros_context,
                 parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    assert message in str(error.value)


def test_a_port_in_use_ends_live_view_with_one_error_line(ros_domain_id) -> None:
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        view = NodeProcess('live_view', ['-p', f'port:={port}'])
        try:
            view.process.wait(timeout=30.0)
        finally:
            rc, output = view.stop()
    assert rc == 2
    lines = output.strip().splitlines()
    assert len(lines) == 1, output
    assert ('[ERROR]' in lines[0] and f"parameter 'port' = {port}: cannot be served on host "
            "'127.0.0.1': Failed to bind port: Address already in use") in lines[0], output


async def _connect(port: int, timeout: float, subprotocol: str = SUBPROTOCOL
                   ) -> websockets.ClientConnection:
    """Connect as the Foxglove app does, retrying until the server listens."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while True:
        try:
            return await websockets.connect(f'ws://127.0.0.1:{port}',
                                            subprotocols=[subprotocol], max_size=None)
        except OSError:
            if loop.time() > deadline:
                raise TimeoutError(f'no Foxglove WebSocket server on port {port} after '
                                   f'{timeout:g} s') from None
            await asyncio.sleep(0.2)


#: Valve commands of the controller in control (0.5 s at 200 Hz) before the session ends.
CONTROLLED_COMMANDS = 100


async def _view_session(port: int, namespace: str, wanted: int) -> dict:
    """Connect, check the advertisement, subscribe, collect frames until enough arrived."""
    connection = await _connect(port, timeout=30.0)
    async with connection:
        assert connection.subprotocol == SUBPROTOCOL
        info = json.loads(await asyncio.wait_for(connection.recv(), 10.0))
        assert info['op'] == 'serverInfo' and info['name'] == f'{namespace}/live_view'
        channels: dict[str, dict] = {}
        while len(channels) < len(TOPIC_TYPES):
            message = json.loads(await asyncio.wait_for(connection.recv(), 10.0))
            if message['op'] == 'advertise':
                channels.update({c['topic']: c for c in message['channels']})
        subscriptions = {1: f'{namespace}/{JOINT_STATES}', 2: f'{namespace}/{VALVE_A_COMMAND}',
                         3: DIAGNOSTICS}
        await connection.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': sid, 'channelId': channels[topic]['id']}
            for sid, topic in subscriptions.items()]}))
        frames: dict[int, list[tuple[int, dict]]] = {sid: [] for sid in subscriptions}
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 30.0
        driving = None          # index of the first valve command that opens the valve

        def enough() -> bool:
            # The states wanted, diagnostics, and 0.5 s of control (a controller slow to
            # start on a loaded machine sends closed valves, 0.0, until then).
            return (len(frames[1]) >= wanted and bool(frames[3]) and driving is not None
                    and len(frames[2]) - driving >= CONTROLLED_COMMANDS)
        while not enough():
            data = await asyncio.wait_for(connection.recv(), max(0.1, deadline - loop.time()))
            if isinstance(data, bytes):
                assert data[0] == 0x01              # message data
                sid, stamp = struct.unpack_from('<IQ', data, 1)
                frames[sid].append((stamp, json.loads(data[13:])))
                if sid == 2 and driving is None and frames[2][-1][1]['data'] != 0.0:
                    driving = len(frames[2]) - 1
    return {'channels': channels, 'frames': frames}


def test_live_view_serves_the_states_the_motor_publishes_in_order(ros_context) -> None:
    namespace = '/lv'
    port = _free_port()
    setpoint = 30.0
    # What the motor publishes, as a DDS subscriber of this process receives it.
    reference = Node('reference', namespace=namespace, context=ros_context)
    published: list[int] = []
    reference.create_subscription(
        JointState, JOINT_STATES,
        lambda m: published.append(Time.from_msg(m.header.stamp).nanoseconds),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(reference)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    remap = ['-r', f'__ns:={namespace}']
    processes = [
        NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')), *remap]),
        NodeProcess('speed_controller', ['--params-file',
                                         str(shipped_config('speed_controller.yaml')), *remap,
                                         '-p', f'initial_setpoint:={setpoint}']),
        NodeProcess('live_view', [*remap, '-p', f'port:={port}']),
    ]
    wanted = 150
    try:
        with stopped_afterwards(processes) as outputs:
            # The reference first, so that the client's whole session is compared.
            wait_until(lambda: len(published) > 0, 30.0, 'joint_states at the reference')
            session = asyncio.run(_view_session(port, namespace, wanted))
    finally:
        executor.shutdown()
        spinner.join()
        reference.destroy_node()
    assert f'serving {len(TOPIC_TYPES)} topics to Foxglove on ws://127.0.0.1:{port}' in \
        outputs['live_view']

    # Every topic advertised under its resolved name, JSON with the type's schema.
    expected = {(name if name.startswith('/') else f'{namespace}/{name}'): msgtype
                for name, msgtype in TOPIC_TYPES.items()}
    channels = session['channels']
    assert set(channels) == set(expected)
    for topic, channel in channels.items():
        assert (channel['encoding'], channel['schemaEncoding'], channel['schemaName']) == (
            'json', 'jsonschema', expected[topic]), topic
        assert json.loads(channel['schema']) == json_schema(expected[topic], TYPESTORE)

    frames = session['frames']
    assert set(frames) == {1, 2, 3}             # nothing of the channels not subscribed
    states = frames[1][-wanted:]
    for stamp, state in states:
        assert state['name'] == [NodeConfig().joint_name]
        values = [*state['position'], *state['velocity'], *state['effort']]
        assert len(values) == 3 and all(math.isfinite(v) for v in values), state
        header = state['header']['stamp']
        assert stamp == header['sec'] * 10 ** 9 + header['nanosec']   # logged at its stamp
    # The motor follows the controller's setpoint (it settles within a fraction of a second).
    assert np.mean([state['velocity'][0] for _, state in states[-20:]]) > 0.5 * setpoint
    # The states published reach the client once each and in order: over the time both
    # saw, the client's stamps are stamps a reliable DDS subscriber received. live_view
    # subscribes best effort (a viewer must never slow the loop down), so on a loaded
    # machine it may miss some, never most.
    served = [stamp for stamp, _ in frames[1]]
    assert np.all(np.diff(served) > 0)
    low, high = max(served[0], published[0]), min(served[-1], published[-1])
    seen = [stamp for stamp in published if low <= stamp <= high]
    assert len(seen) >= wanted // 2
    served_in_window = [stamp for stamp in served if low <= stamp <= high]
    assert set(served_in_window) <= set(seen)
    assert len(served_in_window) >= len(seen) // 2
    commands = frames[2]
    assert commands and all(set(c) == {'data'} and math.isfinite(c['data'])
                            for _, c in commands)
    statuses = [status['name'] for _, array in frames[3] for status in array['status']]
    assert motor_status_name(f'{namespace}/air_motor') in statuses


def _request(*protocol_lines: bytes) -> bytes:
    return b'\r\n'.join([b'GET / HTTP/1.1', b'Host: 127.0.0.1:8765', b'Upgrade: websocket',
                         *protocol_lines, b'Sec-WebSocket-Version: 13'])


def test_the_front_asks_the_server_for_its_name_when_a_client_asks_for_the_former() -> None:
    sdk, former = SUBPROTOCOL.encode(), FORMER_SUBPROTOCOL.encode()
    head, rewritten = rewrite_request(_request(b'Sec-WebSocket-Protocol: ' + former))
    assert rewritten and head.split(b'\r\n') == [
        *_request().split(b'\r\n'), b'Sec-WebSocket-Protocol: ' + sdk]
    # Offered among others, in one header or several, in any case of the header name.
    for lines in ([b'sec-websocket-protocol: x.v2, ' + former],
                  [b'Sec-WebSocket-Protocol: x.v2', b'SEC-WEBSOCKET-PROTOCOL:' + former]):
        head, rewritten = rewrite_request(_request(*lines))
        assert rewritten and head.endswith(b'\r\nSec-WebSocket-Protocol: ' + sdk)
        assert former not in head and b'x.v2' not in head
    # A client that asks for the current name, or for neither, is passed on unchanged.
    for lines in ([b'Sec-WebSocket-Protocol: ' + former + b', ' + sdk],
                  [b'Sec-WebSocket-Protocol: x.v2'], []):
        assert rewrite_request(_request(*lines)) == (_request(*lines), False)
    response = b'HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: ' + sdk
    assert rewrite_response(response) == (b'HTTP/1.1 101 Switching Protocols\r\n'
                                          b'Sec-WebSocket-Protocol: ' + former)


async def _advertisement(port: int, subprotocol: str) -> tuple[str, dict, set[str]]:
    """Connect asking only for ``subprotocol``; return its answer and the advertisement."""
    connection = await _connect(port, 30.0, subprotocol)
    async with connection:
        info = json.loads(await asyncio.wait_for(connection.recv(), 10.0))
        topics: set[str] = set()
        while len(topics) < len(TOPIC_TYPES):
            message = json.loads(await asyncio.wait_for(connection.recv(), 10.0))
            if message['op'] == 'advertise':
                topics.update(channel['topic'] for channel in message['channels'])
        return connection.subprotocol, info, topics


async def _refused_status(port: int, subprotocol: str) -> int:
    await (await _connect(port, 30.0, SUBPROTOCOL)).close()      # it listens
    try:
        await websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[subprotocol])
    except websockets.InvalidStatus as refused:
        return refused.response.status_code
    raise AssertionError(f'a client asking for {subprotocol} was not refused')


def test_live_view_takes_clients_of_either_name_of_the_protocol(ros_domain_id) -> None:
    port = _free_port()
    expected = set(DEFAULT_TOPICS)
    with stopped_afterwards([NodeProcess('live_view', ['-p', f'port:={port}'])]) as outputs:
        for subprotocol in (FORMER_SUBPROTOCOL, SUBPROTOCOL):
            chosen, info, topics = asyncio.run(_advertisement(port, subprotocol))
            assert chosen == subprotocol
            assert info['op'] == 'serverInfo' and info['name'] == '/live_view'
            assert topics == expected
        assert asyncio.run(_refused_status(port, 'x.other.v1')) == 400
    assert f'serving {len(TOPIC_TYPES)} topics to Foxglove on ws://127.0.0.1:{port}' in \
        outputs['live_view']


def test_the_layouts_are_installed_with_the_config() -> None:
    assert {p.name for p in LAYOUTS.iterdir()} == {
        p.name for p in (SOURCE / 'layouts').iterdir()}


def test_the_recording_doc_lists_the_topics_live_view_serves_by_default() -> None:
    text = (SOURCE / 'docs' / 'recording.md').read_text()
    section = text[text.index('| `topics` |'):text.index('**Encoding: JSON.**')]
    assert f'| `topics` | the {len(LiveViewConfig().topics)} topics below |' in section
    paragraph = section[section.index('**Topics.**'):section.index('Each is one')]
    assert set(re.findall(r"`([\w/]+)`", paragraph)) == set(LiveViewConfig().topics)
