"""Recorded runs: load a rosbag2 bag or a ``simulate`` CSV as time series, summarise, plot.

A bag (from ``record`` or ``ros2 bag record``) and a CSV become the same :class:`Run`:
named series on a time axis in s from the start of the run, SI units. In a bag the time
of every sample is its receive time stamp (the bag's time axis, as in PlotJuggler), the
same clock for every topic. Topics are found by their last name components
(``joint_states``, ``chamber_a/pressure``, ...), so a run recorded in a namespace loads too.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from airmotor_sim.interfaces import (
    CELL_PRESSURES,
    CHAMBER_A_PRESSURE,
    CHAMBER_B_PRESSURE,
    DIAGNOSTICS,
    GROUND_TRUTH_JOINT_STATES,
    GROUND_TRUTH_PRESSURE_A,
    GROUND_TRUTH_PRESSURE_B,
    JOINT_STATES,
    LOAD_TORQUE,
    SPEED_SETPOINT,
    TOPIC_TYPES,
    VALVE_A_COMMAND,
    VALVE_B_COMMAND,
)

#: Series of a Float64 topic: relative topic name -> series name.
_FLOAT_TOPICS = {VALVE_A_COMMAND: 'valve_a', VALVE_B_COMMAND: 'valve_b',
                 SPEED_SETPOINT: 'setpoint', LOAD_TORQUE: 'load_torque'}
_PRESSURE_TOPICS = {CHAMBER_A_PRESSURE: 'p_a', CHAMBER_B_PRESSURE: 'p_b',
                    GROUND_TRUTH_PRESSURE_A: 'true_p_a', GROUND_TRUTH_PRESSURE_B: 'true_p_b'}
#: Joint state topics -> prefix of their series (the ground truth beside the measurements).
_JOINT_TOPICS = {JOINT_STATES: '', GROUND_TRUTH_JOINT_STATES: 'true_'}
#: motor_node's /diagnostics key of the cumulative supply mass.
_AIR_SUPPLIED_KEY = re.compile(r'^air supplied \[kg\]$', re.IGNORECASE)
#: simulate's CSV (or NPZ) column -> series name.
_CSV_SERIES = {'omega': 'speed', 'phi': 'position', 'torque': 'effort', 'p_a': 'p_a',
               'p_b': 'p_b', 'mdot_a': 'mdot_a', 'mdot_b': 'mdot_b'}
#: Prefix of the series (and of simulate's CSV columns) of the cell pressures, Pa
#: (``volume_model: cells``: ``p_cell_0`` ...).
CELL_PREFIX = 'p_cell_'


@dataclass(frozen=True)
class Series:
    """Samples of one quantity.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times in s from the start of the run, non-decreasing.
    values : numpy.ndarray
        Values in the SI unit of :data:`SERIES`.
    """

    t: np.ndarray
    values: np.ndarray

    def window(self, start: float, end: float) -> Series:
        """Return the samples with ``start <= t <= end``."""
        keep = (self.t >= start) & (self.t <= end)
        return Series(self.t[keep], self.values[keep])


@dataclass(frozen=True)
class TopicStats:
    """Message count and rate of one recorded topic.

    Attributes
    ----------
    topic, msgtype : str
        Topic name and message type.
    count : int
        Messages in the (windowed) run.
    rate : float
        Mean rate in Hz, (count - 1) / (last - first receive time); NaN below two messages.
    """

    topic: str
    msgtype: str
    count: int
    rate: float


@dataclass
class Run:
    """A run as time series.

    Attributes
    ----------
    source : str
        What was loaded, e.g. ``rosbag2 bag run1 (mcap)``.
    start, end : float
        Time span of the run in s (from the first to the last sample or message).
    series : dict[str, Series]
        Series by name; only those present in the source. From a bag also the header
        stamps of joint_states and of each pressure (``joint_stamp``, ``p_a_stamp``,
        ...: values in s on the run's time axis), the time each sample describes.
    topic_times : dict[str, tuple[str, numpy.ndarray]]
        For a bag: every topic with its type and its message times in s.
    air_source : str
        Where ``air_supplied`` or the mass flows come from, for the summary.
    """

    source: str
    start: float
    end: float
    series: dict[str, Series]
    topic_times: dict[str, tuple[str, np.ndarray]] = field(default_factory=dict)
    air_source: str = ''

    def window(self, start: float | None = None, end: float | None = None) -> Run:
        """Return the part of the run between ``start`` and ``end`` (s, inclusive).

        Raises
        ------
        ValueError
            If the window is empty or outside the run.
        """
        lo = self.start if start is None else start
        hi = self.end if end is None else end
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise ValueError(f'--start {lo:g} s must be before --end {hi:g} s')
        if hi < self.start or lo > self.end:
            raise ValueError(f'window {lo:g} s .. {hi:g} s is outside the run '
                             f'({self.start:g} s .. {self.end:g} s)')
        lo, hi = max(lo, self.start), min(hi, self.end)
        times = {topic: (msgtype, t[(t >= lo) & (t <= hi)])
                 for topic, (msgtype, t) in self.topic_times.items()}
        return replace(self, start=lo, end=hi, topic_times=times,
                       series={name: s.window(lo, hi) for name, s in self.series.items()})

    def topic_stats(self) -> list[TopicStats]:
        """Return count and rate of every topic of the run, by topic name."""
        stats = []
        for topic, (msgtype, t) in sorted(self.topic_times.items()):
            span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
            stats.append(TopicStats(topic, msgtype, len(t),
                                    (len(t) - 1) / span if span > 0 else math.nan))
        return stats


def load_run(path: str | Path) -> Run:
    """Load a bag directory or a CSV or NPZ written by ``python -m airmotor_sim simulate``.

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag directory (with ``metadata.yaml``), a ``.csv`` or a ``.npz`` file.

    Returns
    -------
    Run
        The run's series; see :class:`Run`.

    Raises
    ------
    ValueError
        If ``path`` is neither, or cannot be read as one.
    """
    path = Path(path)
    if path.is_dir():
        return _load_bag(path)
    if path.is_file() and path.suffix.lower() == '.csv':
        return _load_csv(path)
    if path.is_file() and path.suffix.lower() == '.npz':
        return _load_npz(path)
    raise ValueError(f"'{path}' is neither a bag directory nor a .csv or .npz file")


def _pick_topic(topics: dict[str, str], relative: str, msgtype: str,
                namespace: str) -> str | None:
    """Return the bag topic for a relative name: ``namespace/relative`` first, else any."""
    candidates = sorted(name for name, kind in topics.items()
                        if kind == msgtype and (name == '/' + relative
                                                or name.endswith('/' + relative)))
    preferred = f'{namespace.rstrip("/")}/{relative}'
    if preferred in candidates:
        return preferred
    return candidates[0] if candidates else None


def _bag_roles(topics: dict[str, str]) -> dict[str, str]:
    """Map bag topics to the default topic (relative name) each one is."""
    joint_topic = _pick_topic(topics, JOINT_STATES, TOPIC_TYPES[JOINT_STATES], '/')
    namespace = joint_topic.rpartition('/')[0] if joint_topic else '/'
    roles = {}
    for relative, msgtype in TOPIC_TYPES.items():
        topic = _pick_topic(topics, relative.lstrip('/'), msgtype, namespace)
        if topic is not None:
            roles[topic] = relative
    return roles


def _values(role: str, msg) -> list[tuple[str, float]]:
    """Return (series name, value) pairs of a message of a default topic but /diagnostics
    (none for the topics without a series: the faults, the temperatures)."""
    if role in _JOINT_TOPICS:  # the first joint: motor_node publishes one
        prefix = _JOINT_TOPICS[role]
        return [(prefix + name, float(values[0])) for name, values in
                (('position', msg.position), ('speed', msg.velocity), ('effort', msg.effort))
                if len(values)]
    if role in _PRESSURE_TOPICS:
        return [(_PRESSURE_TOPICS[role], float(msg.fluid_pressure))]
    if role in _FLOAT_TOPICS:
        return [(_FLOAT_TOPICS[role], float(msg.data))]
    if role == CELL_PRESSURES:
        return [(f'{CELL_PREFIX}{k}', float(value)) for k, value in enumerate(msg.data)]
    return []


def _described(role: str, msg, start_ns: int) -> list[tuple[str, float]]:
    """Return the (series name, s) of the header stamp of a joint_states or pressure
    message on the run's axis: the time the state describes, beside its receive time
    (``joint_stamp``, ``true_joint_stamp``, ``p_a_stamp``, ...)."""
    if role in _JOINT_TOPICS:
        name = _JOINT_TOPICS[role] + 'joint_stamp'
    elif role in _PRESSURE_TOPICS:
        name = _PRESSURE_TOPICS[role] + '_stamp'
    else:
        return []
    stamp = msg.header.stamp
    return [(name, (stamp.sec * 1_000_000_000 + stamp.nanosec - start_ns) * 1e-9)]


def _air_supplied(msg, status_name: str) -> tuple[str, float] | None:
    """Return (status name, kg) of the status reporting ``air supplied [kg]``, if any.

    Once a status has been found (``status_name``), only that one is read.
    """
    for status in msg.status:
        if status_name and status.name != status_name:
            continue
        for item in status.values:
            if _AIR_SUPPLIED_KEY.match(item.key.strip()):
                try:
                    return status.name, float(item.value)
                except ValueError:
                    break
    return None


def _load_bag(path: Path) -> Run:
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, FileNotFoundError) as exc:
        raise ValueError(f"'{path}' is not a readable rosbag2 bag: {exc}") from None
    samples: dict[str, tuple[list[float], list[float]]] = {}
    air_status = ''
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        roles = _bag_roles(topics)
        if not roles:
            held = ', '.join(f'{t} ({k})' for t, k in sorted(topics.items())) or 'no topic'
            raise ValueError(f"'{path}' has none of the air motor's topics (such as "
                             f"/{JOINT_STATES} {TOPIC_TYPES[JOINT_STATES]}): it holds {held}")
        times: dict[str, list[float]] = {topic: [] for topic in topics}
        listed = reader.message_count
        for connection, stamp, raw in _bag_messages(reader, path):
            t = (stamp - reader.start_time) * 1e-9
            times[connection.topic].append(t)
            role = roles.get(connection.topic)
            if role is None:
                continue
            msg = typestore.deserialize_cdr(raw, connection.msgtype)
            if role == DIAGNOSTICS:
                found = _air_supplied(msg, air_status)
                values = [] if found is None else [('air_supplied', found[1])]
                air_status = air_status or (found[0] if found else '')
            else:
                values = _values(role, msg) + _described(role, msg, reader.start_time)
            for name, value in values:
                ts, vs = samples.setdefault(name, ([], []))
                ts.append(t)
                vs.append(value)
    finally:
        reader.close()
    if not any(times.values()):
        raise ValueError(f"'{path}': none of the {listed} messages its metadata lists can be "
                         'read' if listed else f"'{path}' holds no messages")
    series = {name: Series(np.asarray(ts), np.asarray(vs)) for name, (ts, vs) in samples.items()}
    end = max((t[-1] for t in times.values() if t), default=0.0)
    return Run(source=f'rosbag2 bag {path}', start=0.0, end=end, series=series,
               topic_times={topic: (topics[topic], np.asarray(t)) for topic, t in times.items()},
               air_source=(f"/diagnostics '{air_status}': air supplied [kg]"
                           if air_status else ''))


def _bag_messages(reader, path: Path) -> Iterator[tuple[Any, int, bytes]]:
    """Yield the messages of an open rosbags reader; a ReaderError of the storage (a
    damaged file) becomes the ValueError that names the bag."""
    from rosbags.rosbag2.errors import ReaderError
    try:
        yield from reader.messages()
    except ReaderError as exc:
        raise ValueError(f"'{path}': its messages cannot be read: {exc}") from None


def _load_csv(path: Path) -> Run:
    try:
        with path.open(newline='') as stream:
            rows = list(csv.reader(stream))
        header, body = rows[0], rows[1:]
        data = np.array(body, dtype=float).reshape(len(body), len(header))
    except (OSError, IndexError, ValueError) as exc:
        raise ValueError(f"'{path}' is not a CSV of numbers with a header row: {exc}") from None
    return _simulated_run(path, 'CSV', {name.strip(): data[:, i]
                                        for i, name in enumerate(header)})


def _load_npz(path: Path) -> Run:
    try:
        with np.load(path, allow_pickle=False) as archive:
            columns = {name: np.asarray(archive[name], dtype=float) for name in archive.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"'{path}' is not an NPZ of numeric arrays: {exc}") from None
    if len({len(c) for c in columns.values()}) > 1 or any(c.ndim != 1 for c in columns.values()):
        raise ValueError(f"'{path}': its arrays are not columns of one length")
    return _simulated_run(path, 'NPZ', columns)


def _simulated_run(path: Path, kind: str, columns: dict[str, np.ndarray]) -> Run:
    """The Run of a simulated run's columns, read from a CSV or NPZ file ``kind``."""
    if 't' not in columns or 'omega' not in columns or not len(columns['t']):
        raise ValueError(f"'{path}' has no samples with 't' and 'omega' columns "
                         "(as written by 'python -m airmotor_sim simulate --output')")
    t = columns['t']
    names = {**_CSV_SERIES, **{column: column for column in columns
                                if column.startswith(CELL_PREFIX)}}
    series = {name: Series(t, columns[column]) for column, name in names.items()
              if column in columns}
    return Run(source=f'{kind} {path}', start=float(t[0]), end=float(t[-1]), series=series,
               air_source=('inflow through the valves, positive parts of mdot_a and mdot_b'
                           if 'mdot_a' in series and 'mdot_b' in series else ''))


@dataclass(frozen=True)
class SpeedStats:
    """Rotor speed over part of a run (rad/s); ``setpoint`` is NaN where none was recorded."""

    start: float
    end: float
    setpoint: float
    mean: float
    minimum: float
    maximum: float
    std: float


def _speed_stats(speed: Series, start: float, end: float, setpoint: float,
                 include_end: bool = True) -> SpeedStats | None:
    keep = (speed.t >= start) & ((speed.t <= end) if include_end else (speed.t < end))
    v = speed.values[keep]
    if not len(v):
        return None
    return SpeedStats(start, end, setpoint, float(np.mean(v)), float(np.min(v)),
                      float(np.max(v)), float(np.std(v)))


def speed_statistics(run: Run) -> tuple[SpeedStats | None, list[SpeedStats]]:
    """Return speed statistics over the second half of the run and of each setpoint step.

    The second half is taken so that the start-up transient is left out; each setpoint
    segment (from one setpoint change to the next, or to the end of the run) is likewise
    judged over its second half, its steady part.

    Returns
    -------
    tuple
        Statistics of the second half of the run (None without speed samples) and a list
        with one entry per setpoint segment (empty without a setpoint topic).
    """
    speed = run.series.get('speed')
    if speed is None or not len(speed.values):
        return None, []
    first, last = float(speed.t[0]), float(speed.t[-1])
    overall = _speed_stats(speed, (first + last) / 2, last, math.nan)
    segments: list[SpeedStats] = []
    setpoint = run.series.get('setpoint')
    if setpoint is not None and len(setpoint.values):
        changes = [0] + [i for i in range(1, len(setpoint.values))
                         if setpoint.values[i] != setpoint.values[i - 1]]
        bounds = [float(setpoint.t[i]) for i in changes] + [last]
        for k, i in enumerate(changes):
            lo, hi = bounds[k], bounds[k + 1]
            # A sample at the instant of the next change belongs to the next segment.
            stats = _speed_stats(speed, (lo + hi) / 2, hi, float(setpoint.values[i]),
                                 include_end=k == len(changes) - 1)
            if stats is not None and hi > lo:
                segments.append(replace(stats, start=lo))
    return overall, segments


@dataclass(frozen=True)
class AirConsumption:
    """Air drawn from the supply over a span of the run.

    Attributes
    ----------
    mass : float
        kg drawn between ``start`` and ``end``.
    start, end : float
        The span in s.
    source : str
        Where the figure comes from.
    """

    mass: float
    start: float
    end: float
    source: str

    @property
    def rate(self) -> float:
        """Mean mass flow from the supply in kg/s (NaN for an empty span)."""
        span = self.end - self.start
        return self.mass / span if span > 0 else math.nan


def air_consumption(run: Run) -> AirConsumption | None:
    """Return the air consumption of a run, or None if the run does not record it.

    From motor_node's cumulative ``air supplied [kg]`` in /diagnostics (difference between
    the first and last report in the run), else from a CSV's mass flows: the integral
    (trapezoidal) of the inflow through both valves, which is the supply flow as long as
    a chamber open to exhaust stays above the exhaust pressure.
    """
    supplied = run.series.get('air_supplied')
    if supplied is not None and len(supplied.values) > 1:
        return AirConsumption(float(supplied.values[-1] - supplied.values[0]),
                              float(supplied.t[0]), float(supplied.t[-1]), run.air_source)
    if 'mdot_a' in run.series and 'mdot_b' in run.series:
        t = run.series['mdot_a'].t
        if len(t) > 1:
            inflow = (np.clip(run.series['mdot_a'].values, 0.0, None)
                      + np.clip(run.series['mdot_b'].values, 0.0, None))
            mass = float(np.sum((inflow[1:] + inflow[:-1]) * np.diff(t)) / 2)
            return AirConsumption(mass, float(t[0]), float(t[-1]), run.air_source)
    return None


def format_run_summary(run: Run) -> str:
    """Return the summary printed by ``python -m airmotor_sim summary``."""
    lines = [f'{run.source}: {run.start:.3f} s .. {run.end:.3f} s '
             f'({run.end - run.start:.3f} s)']
    stats = run.topic_stats()
    if stats:
        width = max(len(s.topic) for s in stats)
        lines.append(f'{"topic":<{width}}  {"type":<36}{"count":>8}  rate [Hz]')
        for s in stats:
            rate = f'{s.rate:9.1f}' if math.isfinite(s.rate) else '        -'
            lines.append(f'{s.topic:<{width}}  {s.msgtype:<36}{s.count:>8}  {rate}')
    overall, segments = speed_statistics(run)
    if overall is None:
        lines.append('speed: not recorded')
    else:
        lines.append(f'speed over the second half of the run ({overall.start:.3f} s .. '
                     f'{overall.end:.3f} s): mean {overall.mean:.3f} rad/s, '
                     f'min {overall.minimum:.3f}, max {overall.maximum:.3f}, '
                     f'std {overall.std:.3f} rad/s')
    if segments:
        lines.append('speed per setpoint step, over the second half of each step [rad/s]:')
        lines.append(f'{"from [s]":>9}{"to [s]":>9}{"setpoint":>10}{"mean":>10}'
                     f'{"error":>9}{"min":>10}{"max":>10}{"std":>8}')
        for s in segments:
            lines.append(f'{s.start:9.3f}{s.end:9.3f}{s.setpoint:10.3f}{s.mean:10.3f}'
                         f'{s.mean - s.setpoint:9.3f}{s.minimum:10.3f}{s.maximum:10.3f}'
                         f'{s.std:8.3f}')
    air = air_consumption(run)
    if air is None:
        lines.append('air consumption: not recorded')
    else:
        lines.append(f'air consumption: {air.mass * 1e3:.4f} g over {air.start:.3f} s .. '
                     f'{air.end:.3f} s, mean {air.rate * 1e3:.4f} g/s (from {air.source})')
    return '\n'.join(lines)


def overview_figure(run: Run, title: str = ''):
    """Return a matplotlib Figure of speed and setpoint, pressures and valve commands.

    Three panels on a shared time axis: speed and setpoint in rad/s, both chamber
    pressures in kPa (absolute), both valve spool displacements in mm. A quantity the
    run does not hold is named in its panel as not recorded. A run of the cell model
    (series ``p_cell_0`` ...) has a fourth panel, :func:`_plot_cell_pressures`.
    """
    from matplotlib.figure import Figure

    cells = sorted((name for name in run.series if name.startswith(CELL_PREFIX)),
                   key=lambda name: int(name[len(CELL_PREFIX):]))
    fig = Figure(figsize=(9, 11 if cells else 8))
    axes = list(fig.subplots(4 if cells else 3, 1))
    for ax in axes[1:3]:
        ax.sharex(axes[0])
    panels = (
        (axes[0], 'speed [rad/s]', 1.0, (('speed', 'speed'), ('setpoint', 'setpoint'))),
        (axes[1], 'pressure [kPa, absolute]', 1e-3,
         (('p_a', 'chamber A'), ('p_b', 'chamber B'))),
        (axes[2], 'spool displacement [mm]', 1e3,
         (('valve_a', 'valve A command'), ('valve_b', 'valve B command'))),
    )
    for ax, label, scale, lines in panels:
        missing = []
        for name, legend in lines:
            series = run.series.get(name)
            if series is None or not len(series.values):
                missing.append(legend)
                continue
            t, values, style = series.t, series.values, {}
            if name == 'setpoint':   # a step line, held to the end of the run
                t, values = np.append(t, run.end), np.append(values, values[-1])
                style = {'drawstyle': 'steps-post', 'linestyle': '--'}
            ax.plot(t, values * scale, label=legend, **style)
        if missing:
            ax.text(0.01, 0.04, 'not recorded: ' + ', '.join(missing), transform=ax.transAxes,
                    fontsize=8, color='0.4')
        if len(missing) < len(lines):
            ax.legend(loc='best', fontsize=8)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[2].set_xlabel('time [s]')
    axes[2].set_xlim(run.start, run.end)
    if cells:
        _plot_cell_pressures(axes[3], run, cells)
    fig.suptitle(title or run.source, fontsize=10)
    fig.tight_layout()
    return fig


def _plot_cell_pressures(ax, run: Run, cells: list[str]) -> None:
    """Draw each cell's pressure over the last revolution of the run against the angle
    of its trailing vane, theta_k = phi + k 2pi/N wrapped to [-180, 180) deg (0 at the
    widest gap, +-180 at the contact line): in steady running the cells' curves lie on
    one another, the pressure a cell goes through in a revolution."""
    position = run.series.get('position')
    if position is None or len(position.values) < 2:
        ax.text(0.01, 0.5, 'cell pressures: no rotor position recorded', transform=ax.transAxes)
        return
    phi = position.values
    # The last revolution, or the whole run if it turned less.
    first = np.nonzero(np.abs(phi - phi[-1]) >= 2.0 * math.pi)[0]
    start = position.t[first[-1]] if len(first) else position.t[0]
    pitch = 2.0 * math.pi / len(cells)
    for k, name in enumerate(cells):
        series = run.series[name].window(start, run.end)
        angle = np.interp(series.t, position.t, phi) + k * pitch
        degrees = np.degrees((angle + math.pi) % (2.0 * math.pi) - math.pi)
        order = np.argsort(degrees)
        ax.plot(degrees[order], series.values[order] * 1e-3, linewidth=0.8,
                label=f'cell {k}' if len(cells) <= 8 else None)
    ax.set_xlim(-180.0, 180.0)
    ax.set_xlabel('angle of the cell\'s trailing vane [deg] (0: widest gap, +-180: contact '
                  'line)')
    ax.set_ylabel('cell pressure [kPa, absolute]')
    ax.set_title(f'cell pressures over the last revolution from t = {start:.3f} s', fontsize=9)
    ax.grid(True, alpha=0.3)
    if len(cells) <= 8:
        ax.legend(loc='best', fontsize=7, ncol=2)


def plot_overview(run: Run, path: str | Path, title: str = '') -> None:
    """Write :func:`overview_figure` of ``run`` as a PNG; its directory is created if needed."""
    fig = overview_figure(run, title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
