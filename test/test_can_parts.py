# Copyright 2026 ddmr_twin developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The CAN drive's parts on a fake clock, without a bus: arming, polls, feedback, faults.

Frames are built and decoded by the real ODrive codec and handed to the parts as the
drive's reader and service thread would; ``now`` is a number the test advances.
"""

from collections import Counter
import math

from ddmr_twin.drive.can import arming, odrive
from ddmr_twin.drive.can.arming import Arming, ArmingMachine
from ddmr_twin.drive.can.codec import CURRENT, EncoderFeedback
from ddmr_twin.drive.can.faults import FaultBook, FaultRecord
from ddmr_twin.drive.can.feedback import FeedbackStore, MotorFeedback
from ddmr_twin.drive.can.polling import PollScheduler
from ddmr_twin.drive.can.settings import CanSettings
import pytest

from can_fixtures import ROBOT  # noqa: I100 - the test tree's shared set-up


class Parts:
    """A feedback store, a fault book and an arming machine as the drive wires them."""

    def __init__(self, **settings) -> None:
        self.settings = CanSettings(**settings)
        self.codec = odrive.OdriveCodec(self.settings.node_ids)
        self.store = FeedbackStore(ROBOT, self.settings, self.codec)
        self.counters = Counter()
        self.notices = []
        self.faults = FaultBook(self.settings.fault_recovery,
                                self.settings.auto_recovery_limit,
                                self.settings.auto_recovery_window, self.counters,
                                lambda level, text: self.notices.append((level, text)))
        self.machine = ArmingMachine(self.codec, self.settings, None, self.faults,
                                     self.counters, self.faults.notify)
        self.motor = self.store.motors[0]
        self.motor.arming = Arming.WAITING

    def hear(self, message, now: float) -> None:
        """Decode ``message`` and store it as received at ``now`` (the reader's work)."""
        self.store.apply(self.codec.decode(message), now, now)

    def heartbeat(self, now: float, state=odrive.CLOSED_LOOP_CONTROL, error: int = 0) -> None:
        """Hear a heartbeat of the left controller at ``now``."""
        self.hear(odrive.heartbeat(0, error, state), now)

    def tick(self, now: float) -> list:
        """Run the left motor's service tick: return the frames it sends."""
        out = []
        self.faults.apply(self.machine.transition(0, self.motor, now, out), now)
        return out


def commands(frames: list) -> list:
    return [frame.arbitration_id & 0x1F for frame in frames]


def test_arming_waits_for_the_controller_requests_closed_loop_and_confirms_it():
    parts = Parts()
    assert parts.tick(10.0) == [] and parts.motor.arming is Arming.WAITING
    parts.heartbeat(10.05, odrive.IDLE)            # heard: arming, not a fault
    frames = parts.tick(10.1)
    assert parts.motor.arming is Arming.ACTIVATING and parts.faults.fault is None
    assert commands(frames) == [odrive.SET_CONTROLLER_MODE, odrive.SET_AXIS_STATE]
    assert parts.notices == [('info', 'left motor (node 0): controller heard (IDLE): '
                                      'arming it')]
    assert parts.tick(10.5) == []                  # no resend before ACTIVATION_RETRY
    assert commands(parts.tick(10.1 + arming.ACTIVATION_RETRY)) == [
        odrive.SET_CONTROLLER_MODE, odrive.SET_AXIS_STATE]
    # a closed-loop heartbeat received before the first request does not arm
    parts.motor.received['status'] = 10.09
    parts.motor.running = True
    parts.tick(10.65)
    assert parts.motor.arming is Arming.ACTIVATING
    parts.heartbeat(10.7)
    parts.tick(10.71)
    assert parts.motor.arming is Arming.ARMED
    assert any('cannot check the ODrive watchdog' in text for _, text in parts.notices)


def test_arming_that_does_not_reach_closed_loop_in_time_faults_and_latches():
    parts = Parts()
    parts.heartbeat(0.0, odrive.IDLE)
    parts.tick(0.0)
    now = 0.0
    while parts.motor.arming is Arming.ACTIVATING:
        now += 0.01
        parts.heartbeat(now, odrive.IDLE)
        parts.tick(now)
    assert now == pytest.approx(arming.ACTIVATION_TIMEOUT, abs=0.011)
    record = parts.motor.fault_record
    assert (record.side, record.kind, record.since) == (0, 'arming', now)
    assert record.text.startswith('left motor (node 0) did not enter closed-loop velocity '
                                  'control within 3 s (last heartbeat IDLE')
    assert parts.faults.latched == {(0, 'arming'): record}     # latch: the default
    assert parts.faults.fault == record.text + ' (latched until ~/clear_faults)'
    parts.tick(now + 10.0)
    assert parts.motor.arming is Arming.FAULTED and parts.counters['rearms'] == 0


def test_a_controller_error_reads_why_and_auto_recovery_rearms_up_to_its_limit():
    parts = Parts(fault_recovery='auto', auto_recovery_limit=1)
    parts.motor.arming = Arming.ARMED
    parts.heartbeat(1.0, odrive.IDLE, error=0x20)     # DRV_FAULT
    parts.tick(1.0)
    assert parts.motor.arming is Arming.FAULTED and parts.motor.ask_errors
    assert parts.faults.fault == 'left motor (node 0): IDLE, errors DRV_FAULT'
    parts.hear(odrive.get_error(0, 0x20, 0x20), 1.02)      # Get_Error's answer
    parts.heartbeat(1.05, odrive.IDLE, error=0x20)
    parts.tick(1.05)
    assert parts.faults.fault.endswith('DRV_FAULT (disarm reason: DRV_FAULT)')
    # the record is what the diagnostics count, not a string parsed back
    assert parts.motor.fault_record.disarm_reason == ('DRV_FAULT',)
    parts.tick(1.0 + arming.REARM_DELAY - 0.01)
    assert parts.motor.arming is Arming.FAULTED        # not before REARM_DELAY
    frames = parts.tick(1.0 + arming.REARM_DELAY)
    assert commands(frames)[:1] == [odrive.CLEAR_ERRORS]
    assert parts.motor.arming is Arming.ACTIVATING and parts.counters['rearms'] == 1
    assert parts.faults.fault is None and parts.counters['recoveries'] == 1
    # the second fault in the window: the limit is reached, it latches and says so
    parts.motor.arming = Arming.ARMED
    parts.heartbeat(3.0, odrive.IDLE, error=0x20)
    parts.tick(3.0)
    assert set(parts.faults.latched) == {(0, 'controller'), (None, 'policy')}
    assert parts.notices[-1] == ('warn', 'can.fault_recovery auto: 1 recoveries in 60 s '
                                         'reached, latched until ~/clear_faults')
    parts.tick(3.0 + 2 * arming.REARM_DELAY)
    assert parts.motor.arming is Arming.FAULTED and parts.counters['rearms'] == 1
    assert parts.faults.counts == [2, 0] and parts.faults.take_window(0)[0] > 0


def test_a_heartbeat_outside_closed_loop_after_a_feedback_gap_is_a_reboot():
    parts = Parts(feedback_timeout=0.1, heartbeat_timeout=0.3)
    parts.motor.arming = Arming.ARMED
    parts.hear(odrive.encoder_estimates(0, 1.0, 0.0), 5.0)
    parts.heartbeat(5.0)
    assert parts.store.conditions(0, 5.05) == []
    gap = parts.store.conditions(0, 5.2)            # silent for 0.2 s: a feedback fault
    assert [(r.side, r.kind) for r in gap] == [(0, 'feedback')]
    assert parts.motor.gap_since == 5.2 and not parts.motor.status_trusted
    parts.hear(odrive.encoder_estimates(0, 1.0, 0.0), 5.3)
    parts.heartbeat(5.3, odrive.IDLE)               # back, IDLE, no errors
    parts.tick(5.3)
    assert parts.motor.fault_record.kind == 'reboot'
    assert 'rebooted (or was disarmed): IDLE after a feedback gap' in parts.faults.fault


def test_late_answers_arriving_together_do_not_stop_the_polling():
    # the poll scheduler at 100 Hz: Iq answers come two at a time every other period (a
    # slow controller or a loaded machine). Comparing with the last request only took two
    # frames for a cyclic Iq and stopped polling for a second; frames against requests
    # since the polling began keep it going. A cyclic Iq (frames without requests) still
    # stops it.
    scheduler = PollScheduler(odrive.OdriveCodec(), 0.01)
    motor = MotorFeedback()
    for step in range(40):
        now = 100.0 + 0.01 * step
        motor.received['encoder'] = now
        if step % 2 == 1 and motor.polls[CURRENT] >= 2:
            motor.counts[CURRENT] += 2          # two late answers at once
            motor.received[CURRENT] = now
        scheduler.due(0, motor, now, False, [])
    assert motor.polls[CURRENT] >= 38               # one request per period
    polls = motor.polls[CURRENT]
    for step in range(40, 60):                      # now Iq arrives by itself, 3/period
        now = 100.0 + 0.01 * step
        motor.received['encoder'] = motor.received[CURRENT] = now
        motor.counts[CURRENT] += 3
        scheduler.due(0, motor, now, False, [])
    assert motor.polls[CURRENT] - polls <= 2


def test_polling_starts_after_its_delay_and_a_silent_motor_is_only_asked_for_its_encoder():
    scheduler = PollScheduler(odrive.OdriveCodec(), 0.01)
    motor = MotorFeedback()
    motor.received.update(encoder=0.0, current=0.0, bus=0.0, temperature=0.0)
    out = []
    scheduler.due(0, motor, 0.02, False, out)       # 2 periods: not yet
    assert out == []
    scheduler.due(0, motor, 0.026, False, out)      # 2.6 periods > POLL_AFTER: encoder, Iq
    assert [(f.arbitration_id & 0x1F, f.is_remote_frame) for f in out] == [
        (odrive.GET_ENCODER_ESTIMATES, True), (odrive.GET_IQ, True)]
    out.clear()
    scheduler.due(0, motor, 0.03, True, out)        # silent: the encoder only, Iq afresh
    assert commands(out) == [] and CURRENT not in motor.polled
    scheduler.due(0, motor, 0.032, True, out)
    assert commands(out) == [odrive.GET_ENCODER_ESTIMATES]
    out.clear()
    scheduler.due(0, motor, 2.4, False, out)        # the slow kinds: 2.5 s of 1 s periods
    assert odrive.GET_BUS_VOLTAGE_CURRENT not in commands(out)
    scheduler.due(0, motor, 2.6, False, out)
    assert odrive.GET_BUS_VOLTAGE_CURRENT in commands(out)


def test_rebasing_continues_the_wheel_angle_by_the_trapezoid_of_the_velocities():
    # the reader's rule (no bus): a position step the velocity does not explain moves the
    # origin so the angle continues by (v0 + v1) / 2 dt; a lagging position between
    # regular frames (the emulator on a loaded machine) is not a reboot
    store = FeedbackStore(ROBOT, CanSettings(), odrive.OdriveCodec())
    motor = store.motors[0]
    scale = 2 * math.pi / ROBOT.motor.gear_ratio
    store.apply(EncoderFeedback(0, 3.0, 20.0), 100.00, 1.0)
    store.apply(EncoderFeedback(0, 3.0, 20.0), 100.09, 1.09)   # lagging 1.8 rev
    assert motor.rebases == 0
    before = motor.position - motor.origin
    store.apply(EncoderFeedback(0, 0.0, 0.0), 101.09, 2.09)    # 1 s gap, back at 0
    assert motor.rebases == 1
    assert store.wheel_states(None).position[0] == pytest.approx(
        scale * (before + 0.5 * 20.0 * 1.0))
    assert 'rebooted' in motor.reboots[0].text and motor.reboots[0].kind == 'reboot'
    store.apply(EncoderFeedback(0, 0.06, 6.0), 101.10, 2.10)   # on as the encoder moves
    assert store.wheel_states(None).position[0] == pytest.approx(
        scale * (before + 10.0 + 0.06))


def test_bunched_stamps_are_no_reboot_but_a_reset_between_regular_frames_is():
    # a sender that catches up after a stall (or an adapter stamping on receipt) bunches
    # the stamps: two readings 0.1 s (can.feedback_timeout) of travel apart stamped 2 ms
    # apart are not a reboot; a reset to 0 at the same speed is
    store = FeedbackStore(ROBOT, CanSettings(), odrive.OdriveCodec())
    motor = store.motors[0]
    assert store.settings.feedback_timeout == 0.1
    store.apply(EncoderFeedback(0, 5.0, 17.0), 100.000, 1.000)
    store.apply(EncoderFeedback(0, 5.0 + 17.0 * 0.102, 17.0), 100.002, 1.002)
    assert motor.rebases == 0
    # the bound: 0.5 rev + 17 rev/s (2 ms + 0.1 s) beyond the 2 ms trapezoid
    store.apply(EncoderFeedback(0, 6.734 + 0.034 + 0.5 + 1.734 + 0.01, 17.0), 100.004,
                1.004)
    assert motor.rebases == 1
    store.apply(EncoderFeedback(0, 0.0, 17.0), 100.014, 1.014)     # a reset to 0
    assert motor.rebases == 2 and 'rebooted' in motor.reboots[-1].text


def test_fault_book_latches_by_default_and_keeps_a_fault_that_recurs_as_one():
    counters = Counter()
    book = FaultBook('latch', 3, 60.0, counters, lambda level, text: None)
    first = FaultRecord(1, 'feedback', 'right motor: no encoder feedback', 1.0)
    book.apply([first], 1.0)
    again = FaultRecord(1, 'feedback', 'right motor: no encoder feedback', 1.5)
    book.apply([again], 1.5)
    assert again.since == 1.0 and counters['faults'] == 1 and book.counts == [0, 1]
    book.apply([], 2.0)                             # the cause ended: latched all the same
    assert book.fault == 'right motor: no encoder feedback (latched until ~/clear_faults)'
    assert book.texts(0) == [] and len(book.texts(1)) == 1
    assert book.clear() == ['right motor: no encoder feedback'] and book.fault is None


class FakeClock:
    """Monotonic seconds that move only when the loop sleeps or a callback stalls."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


def run_periodic(catch_up: float, stalls: dict, calls: int) -> tuple:
    """Run a 100 Hz PeriodicThread on a fake clock; return call times, lateness, resyncs."""
    from ddmr_twin.control.periodic import PeriodicThread
    import threading
    clock = FakeClock()
    times, lateness, resyncs = [], [], []
    done = threading.Event()

    def callback():
        if len(times) == calls:
            return                  # done: the loop spins on until it is stopped
        times.append(round(clock.now, 6))
        clock.now += stalls.get(len(times), 0.0)
        if len(times) == calls:
            done.set()
    thread = PeriodicThread('test_fake_clock', 100.0, callback, on_lateness=lateness.append,
                            catch_up=catch_up, on_resync=lambda: resyncs.append(clock.now),
                            clock=clock, sleep=clock.sleep)
    assert done.wait(5.0)
    thread.stop()
    resyncs = [t for t in resyncs if t <= times[-1]]
    return times, [round(x, 6) for x in lateness[:calls]], resyncs


def test_periodic_thread_catches_up_missed_periods_within_its_limit_then_resyncs():
    # the emulator's loop (a controller's timer): a wake-up 35 ms late runs the missed
    # periods back to back and keeps the schedule; after a 0.5 s stall it runs one and
    # restarts the schedule from there (on_resync), never a burst of 50
    times, lateness, resyncs = run_periodic(0.1, {3: 0.035, 8: 0.5}, 12)
    assert times == [0.01, 0.02, 0.03, 0.065, 0.065, 0.065, 0.07, 0.08, 0.58, 0.59, 0.6, 0.61]
    assert lateness[3:6] == [0.025, 0.015, 0.005] and lateness[8] == 0.49
    assert resyncs == [0.58]
    # catch_up 0 (the sim's physics loop, whose pacer runs the missed model ticks): one
    # wake-up at once, then on the period from that wake-up
    times, lateness, resyncs = run_periodic(0.0, {3: 0.035}, 6)
    assert times == [0.01, 0.02, 0.03, 0.065, 0.075, 0.085] and resyncs == [0.065]
    assert lateness[3] == 0.025


def test_the_udp_multicast_wire_layout_is_the_one_of_the_installed_python_can():
    # the transport reads python-can's udp_multicast datagrams itself: if python-can changes
    # their fields or can.Message's slots, this fails (the transport would fall back to
    # python-can's own, slower unpacking, or misread a renamed field)
    import can
    from can.interfaces.udp_multicast.utils import pack_message
    from ddmr_twin.drive.can import transport
    import msgpack
    unpack = transport.udp_multicast_unpacker()
    assert unpack.slot_filling, 'can.Message slots changed: ' + str(can.Message.__slots__)
    messages = [
        can.Message(arbitration_id=0x09, is_extended_id=False, data=bytes(range(8))),
        can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, data=b'\x01\x02'),
        can.Message(arbitration_id=0x14, is_extended_id=False, is_remote_frame=True, dlc=8),
        can.Message(arbitration_id=0x03, is_extended_id=False, is_fd=True, bitrate_switch=True,
                    error_state_indicator=True, data=bytes(12), channel='x'),
    ]
    for message in messages:
        datagram = pack_message(message)
        assert set(msgpack.unpackb(datagram, raw=False)) == transport.UDP_MULTICAST_FIELDS
        ours = unpack(datagram, 123.5)
        assert isinstance(ours, can.Message) and ours.timestamp == 123.5 and ours.is_rx
        for slot in transport.MESSAGE_SLOTS - {'timestamp', 'is_rx'}:
            assert getattr(ours, slot) == getattr(message, slot), slot
        assert ours.equals(message, timestamp_delta=None)
    with pytest.raises(ValueError, match='impossible frame'):
        unpack(msgpack.packb({**msgpack.unpackb(pack_message(messages[0])),
                              'arbitration_id': 0x800}), 0.0)
