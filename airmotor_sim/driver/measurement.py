"""The measurement stage of the driver: from the true state to what is published.

Each publication's true state goes through the sensor models
(:class:`~airmotor_sim.driver.sensors.SensorChain`; with every model off the
measurement is the true state itself) and then the faults on the output
(:mod:`airmotor_sim.driver.faults`: ``feedback_loss`` publishes nothing,
``sensor_freeze`` repeats the last values with new stamps). With a sensor model on the
true state is kept as the ground truth, which the node publishes beside the
measurement whether or not the measurement was published.
"""

from __future__ import annotations

from dataclasses import replace

from airmotor_sim.driver.faults import FEEDBACK_LOSS, SENSOR_FREEZE
from airmotor_sim.driver.sensors import Sample, SensorChain, SensorSettings


class Measurement:
    """True samples in, published measurements and ground truth out.

    Parameters
    ----------
    settings : SensorSettings
        The sensor models' settings (read-only: one stage per node).
    """

    def __init__(self, settings: SensorSettings) -> None:
        self.sensors = SensorChain(settings)
        #: True when the sensor models need every physics tick's true state
        #: (:meth:`observe`), not only the published ones.
        self.observes_ticks = self.sensors.observes_ticks
        self._keeps_ground_truth = settings.on
        self._ground_truth: Sample | None = None
        self._feedback_lost = False
        self._freezing = False
        self._frozen: Sample | None = None           # sensor_freeze: the values it repeats
        self._last_measurement: Sample | None = None

    def observe(self, truth: Sample) -> None:
        """Take the true state of a physics tick (only when :attr:`observes_ticks`)."""
        self.sensors.observe(truth)

    def publish(self, truth: Sample) -> Sample | None:
        """Return what is published of the true state now, faults applied (None:
        nothing)."""
        if self._keeps_ground_truth:
            self._ground_truth = truth
        measured = self.sensors.measure(truth)
        if measured is not None:
            self._last_measurement = measured
        if self._feedback_lost:
            return None
        if self._freezing and measured is not None:
            self._frozen = self._frozen or measured
            return replace(self._frozen, stamp_ns=measured.stamp_ns)
        return measured

    def take_ground_truth(self) -> Sample | None:
        """Return, once, the true state of the last publication due (with sensor models on).

        Returns
        -------
        Sample or None
            Stamped with the time of the state; None if no publication was due since
            the last call, or every sensor model is off (then the measurement is the
            truth). It is returned whether or not the measurement was published (a
            ``feedback_loss`` does not stop it).
        """
        truth, self._ground_truth = self._ground_truth, None
        return truth

    def set_fault(self, name: str, injected: bool) -> None:
        """Inject or clear an output fault (``feedback_loss`` or ``sensor_freeze``)."""
        if name == FEEDBACK_LOSS:
            self._feedback_lost = injected
        elif name == SENSOR_FREEZE:
            self._freezing = injected
            self._frozen = self._last_measurement if injected else None
        else:
            raise ValueError(f'{name} is not a fault of the measurement')

    def restart(self) -> None:
        """Forget the past states (after a reset, or a jump of the clock)."""
        self.sensors.restart()
