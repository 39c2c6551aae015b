"""The host's protocol session (worm_ros/pump_link/session.py) without a port or real time.

A fake clock and scripted board lines drive ``LinkSession``; each test reads the frames it
returns. Deterministic: the first seq is fixed, nothing sleeps, no pty.
"""
from __future__ import annotations

import pytest

from worm_sim.vocabulary import Valve
from worm_ros.pump_link import codec
from worm_ros.pump_link.codec import BoardFault, State, Verb
from worm_ros.pump_link.link import RateLimitedLog
from worm_ros.pump_link.session import (BOARD_CLOCK_WINDOW_S, BoardClock, FaultLatched,
                                        BoardReset, Level, LinkSession, LogRecord, Phase, Replied,
                                        SessionConfig, UPTIME_WRAP_WINDOW_MS, uptime_went_back)

CONFIG = SessionConfig(arm_timeout_ms=500, heartbeat_s=0.1, reply_timeout_s=0.2, max_retries=3,
                       telemetry_hz=50, max_pressure_pa=12000, max_on_ms=8000, max_duty=900)
FIRST_SEQ = 100


def parse(frame: bytes) -> tuple[int, Verb, tuple[int, ...]]:
    """(seq, verb, args) of a host frame."""
    seq, verb, *args = codec.check_frame(frame.rstrip(b'\n')).split(' ')
    return int(seq), Verb(verb), tuple(int(a) for a in args)


class Rig:
    """A session, a fake monotonic clock (s) and a scripted board with its uptime (ms)."""

    def __init__(self, config: SessionConfig = CONFIG) -> None:
        self.session = LinkSession(config, first_seq=FIRST_SEQ)
        self.now = 1000.0
        self.uptime_ms = 5000
        self.sent: list[bytes] = []
        self.events: list = []
        self.last_answered = 0  # the board's last_seq

    def step(self, dt: float = 0.0, *board_lines: str) -> list[tuple[int, Verb, tuple]]:
        """Advance the clock by dt, deliver the board's lines; the frames sent, parsed."""
        self.now += dt
        data = b''.join(codec.encode_frame(body) for body in board_lines)
        out = self.session.step(self.now, data)
        self.sent += out.frames
        self.events += out.events
        return [parse(f) for f in out.frames]

    def last(self) -> tuple[int, Verb, tuple]:
        return parse(self.sent[-1])

    def reply(self, dt: float = 0.001, body: str = 'OK') -> list[tuple[int, Verb, tuple]]:
        """The board answers the last frame sent; a HELLO, when ``body`` is 'OK', with the
        version it was offered."""
        seq, verb, args = self.last()
        self.last_answered = 0 if verb is Verb.HELLO and body.startswith('OK') else seq
        if verb is Verb.HELLO and body == 'OK':
            body = f'OK {args[0]} wormpump 1.1.0 POR'
        return self.step(dt, f'{seq} {body}')

    def telemetry(self, dt: float = 0.001, state: State = State.DISARMED,
                  faults: BoardFault = BoardFault(0), duty: int = 0, valve: int = Valve.VENT,
                  pressure_pa: int = 0, uptime_ms: int | None = None,
                  target_pa: int = 0) -> list[tuple[int, Verb, tuple]]:
        """A telemetry line; in a version-2 session with the target field, as a board sends it."""
        self.uptime_ms = self.uptime_ms + 20 if uptime_ms is None else uptime_ms
        target = f' {target_pa}' if (self.session.proto or 1) >= codec.PROTO_TARGETS else ''
        return self.step(dt, f'T {self.uptime_ms} {pressure_pa} {duty} {valve} {int(state)} '
                             f'{int(faults):02X} {self.last_answered}{target}')

    def ready(self, armed: bool = True) -> None:
        """Connect, handshake, and (if armed) arm with the pump off and the valve vented."""
        self.session.set_wish(armed=armed)
        self.session.connected()
        assert self.step()[0][1] is Verb.HELLO
        assert self.reply()[0][1] is Verb.LIM
        assert self.reply()[0][1] is Verb.RATE
        assert self.reply() == []  # the board's state comes from current telemetry
        sent = self.telemetry()
        if armed:
            assert sent[0][1] is Verb.ARM
            assert self.reply() == []
            assert self.telemetry(state=State.ARMED) == []
        assert self.session.phase is Phase.READY and self.session.board_known


def test_handshake_sends_hello_then_the_configured_limits_and_rate_then_arms():
    rig = Rig()
    rig.session.set_wish(armed=True)
    assert rig.step() == []  # no port yet
    rig.session.connected()
    assert rig.step() == [(FIRST_SEQ, Verb.HELLO, (codec.PROTO_VERSION,))]
    assert rig.session.phase is Phase.HELLO
    assert rig.reply() == [(FIRST_SEQ + 1, Verb.LIM, (12000, 8000, 900))]
    assert rig.session.phase is Phase.SETUP
    assert rig.reply() == [(FIRST_SEQ + 2, Verb.RATE, (50,))]
    assert rig.reply() == []
    # telemetry from before the last reply (an older last_seq) does not count as current
    rig.last_answered = FIRST_SEQ + 1
    assert rig.telemetry() == [] and not rig.session.board_known
    rig.last_answered = FIRST_SEQ + 2
    assert rig.telemetry() == [(FIRST_SEQ + 3, Verb.ARM, (500,))]
    assert rig.session.phase is Phase.READY and rig.session.counts['handshakes'] == 1
    replied = [(e.verb, e.reply.ok) for e in rig.events if isinstance(e, Replied)]
    assert replied == [(Verb.HELLO, True), (Verb.LIM, True), (Verb.RATE, True)]


def test_hello_is_repeated_until_a_board_in_its_bootloader_answers():
    rig = Rig()
    rig.session.connected()
    hellos = rig.step()
    for _ in range(12):
        hellos += rig.step(CONFIG.reply_timeout_s)
    assert {verb for _, verb, _ in hellos} == {Verb.HELLO}
    assert len(hellos) >= 10 and rig.session.phase is Phase.HELLO


def test_no_reply_retransmits_the_same_frame_after_the_reply_timeout():
    rig = Rig()
    rig.ready()
    rig.session.set_wish(duty=400, valve=Valve.CLOSED)
    first = rig.step()
    assert first[0][1:] == (Verb.SET, (400, Valve.CLOSED))
    frame = rig.sent[-1]
    assert rig.step(CONFIG.reply_timeout_s * 0.99) == []
    assert rig.step(CONFIG.reply_timeout_s * 0.02) == first
    assert rig.sent[-1] == frame and rig.session.counts['retransmits'] == 1
    assert rig.reply() == []
    assert rig.session.counts['lost_commands'] == 0


def test_a_crc_error_from_the_board_retransmits_at_once():
    rig = Rig()
    rig.ready()
    rig.session.set_wish(duty=250, valve=Valve.CLOSED)
    first = rig.step()
    assert rig.step(0.0, '? ERR CRC') == first  # no wait for the reply timeout
    assert rig.session.counts['board_crc_errors'] == 1


def test_three_lost_commands_in_a_row_restart_the_handshake():
    rig = Rig()
    rig.ready()
    lost = 0
    sent = rig.step(CONFIG.heartbeat_s)  # a PING
    while rig.session.phase is Phase.READY:
        assert all(verb is Verb.PING for _, verb, _ in sent)
        sent = rig.step(CONFIG.reply_timeout_s)
        lost = rig.session.counts['lost_commands']
        assert lost <= 3
    assert lost == 3
    assert rig.session.phase is Phase.HELLO and not rig.session.board_known
    assert rig.step()[0][1] is Verb.HELLO
    assert rig.session.counts['retransmits'] == 3 * CONFIG.max_retries


def test_two_lost_commands_then_an_answer_do_not_restart():
    rig = Rig()
    rig.ready()
    rig.step(CONFIG.heartbeat_s)
    while rig.session.counts['lost_commands'] < 2:
        rig.step(CONFIG.reply_timeout_s)
    assert rig.step()[0][1] is Verb.PING  # a new command, answered
    assert rig.reply() == [] and rig.session.phase is Phase.READY
    rig.step(CONFIG.heartbeat_s)
    while rig.session.counts['lost_commands'] < 4:  # two more are not three in a row
        rig.step(CONFIG.reply_timeout_s)
    assert rig.session.phase is Phase.READY


def test_boot_restarts_the_handshake():
    rig = Rig()
    rig.ready()
    assert rig.step(0.001, 'E BOOT 1 wormpump 1.0.0 WDT')[0][1] is Verb.HELLO
    assert rig.session.boot.reset_cause == 'WDT'
    assert any(isinstance(e, BoardReset) for e in rig.events)
    assert rig.session.counts['board_resets'] == 1


def test_uptime_going_backwards_restarts_the_handshake():
    rig = Rig()
    rig.ready()
    assert rig.telemetry(state=State.DISARMED, uptime_ms=120)[0][1] is Verb.HELLO
    assert rig.session.counts['board_resets'] == 1


def test_the_uptime_wrap_is_no_reset():
    rig = Rig()
    rig.ready()
    top = codec.UPTIME_MODULUS_MS - 10
    assert rig.telemetry(state=State.ARMED, uptime_ms=top) == []
    assert rig.telemetry(state=State.ARMED, uptime_ms=10) == []  # 20 ms later, wrapped
    assert rig.session.phase is Phase.READY and rig.session.counts['board_resets'] == 0
    assert rig.session.stats()['telemetry_hz_board'] > 0  # the board's clock counted on
    assert not uptime_went_back(top, UPTIME_WRAP_WINDOW_MS - 11)
    assert uptime_went_back(top, UPTIME_WRAP_WINDOW_MS)
    assert uptime_went_back(2_000_000_000, 300)  # a reset after 23 days


def test_a_sample_is_stamped_at_the_boards_uptime_on_the_host_clock_not_at_its_arrival():
    """Lines that arrive 2..40 ms after their sample (a host late by up to two periods) are
    stamped at their sample plus the shortest delay seen, 2 ms; across the uptime's wrap too,
    and a new boot's clock is learnt afresh."""
    rig = Rig()
    rig.ready()                           # the handshake's lines, 1 ms apart, leave the window
    rig.now += BOARD_CLOCK_WINDOW_S
    delays_s = [0.002, 0.031, 0.017, 0.040, 0.009, 0.025] * 4
    board_s, stamps = rig.now, []         # the host time of the board's samples
    for delay_s in delays_s:
        board_s += 0.020
        rig.now = board_s + delay_s - 0.001   # telemetry() adds 1 ms to the clock
        rig.telemetry(state=State.ARMED)
        assert rig.session.telemetry_s == pytest.approx(board_s + delay_s)
        stamps.append(rig.session.telemetry_sample_s - board_s)
    assert stamps[0] == pytest.approx(0.002) and max(stamps) == pytest.approx(0.002)
    rig.now += 0.001
    rig.telemetry(state=State.ARMED, uptime_ms=codec.UPTIME_MODULUS_MS - 5)  # jumps: the offset
    rig.telemetry(state=State.ARMED, uptime_ms=15, dt=0.020)                 # too, then wraps
    assert rig.session.telemetry_sample_s == pytest.approx(rig.session.telemetry_s, abs=1e-9)
    rig.telemetry(state=State.DISARMED, uptime_ms=100, dt=0.020)            # a reset
    assert rig.session.telemetry_sample_s == pytest.approx(rig.session.telemetry_s, abs=1e-9)


def test_the_board_clock_follows_a_drift_within_its_window():
    clock, uptime_s = BoardClock(), 0.0
    for i in range(2000):                  # the board's crystal 1000 ppm slow, 20 ms lines
        uptime_s += 0.020 * (1 - 1e-3)
        arrival_s = 0.020 * i + (0.001 if i % 7 == 0 else 0.015)
        sample_s = clock.sample_s(uptime_s, arrival_s)
        assert sample_s <= arrival_s
    # the stamp trails the sample by the offset's change over one window at most
    assert 0.020 * 1999 + 0.001 - sample_s <= 1e-3 * BOARD_CLOCK_WINDOW_S + 1e-9


def test_a_link_only_fault_is_cleared_and_the_board_rearmed():
    rig = Rig()
    rig.ready()
    rig.session.set_wish(duty=600, valve=Valve.CLOSED)
    rig.step()
    rig.reply()
    assert rig.step(0.001, 'E FAULT 01 LINK') == [(rig.last_answered + 1, Verb.CLEAR, ())]
    assert FaultLatched(BoardFault.LINK, 'LINK') in rig.events
    assert rig.reply() == [(rig.last_answered + 1, Verb.ARM, (500,))]
    assert rig.reply() == [(rig.last_answered + 1, Verb.SET, (600, Valve.CLOSED))]
    assert rig.session.counts['link_faults_cleared'] == 1


@pytest.mark.parametrize('faults', [BoardFault.OVERPRESSURE, BoardFault.SENSOR, BoardFault.ONTIME,
                                    BoardFault.LINK | BoardFault.OVERPRESSURE])
def test_other_faults_wait_for_the_owners_clear(faults):
    rig = Rig()
    rig.ready()
    for _ in range(5):
        assert rig.telemetry(dt=CONFIG.heartbeat_s, state=State.FAULT, faults=faults) == []
    warnings = [e for e in rig.events if isinstance(e, LogRecord) and e.key == 'boardfault']
    assert len(warnings) == 1  # said once, not on every line
    rig.session.request_clear()
    assert rig.step()[0][1] is Verb.CLEAR
    assert rig.reply()[0][1] is Verb.ARM


def test_two_faults_latched_in_one_tick_are_two_events_and_wait_for_clear():
    rig = Rig()
    rig.ready()
    both = BoardFault.OVERPRESSURE | BoardFault.SENSOR
    assert rig.step(0.001, f'E FAULT {int(both):02X} OVERPRESSURE',
                    f'E FAULT {int(both):02X} SENSOR') == []
    assert [e for e in rig.events if isinstance(e, FaultLatched)] == [
        FaultLatched(both, 'OVERPRESSURE'), FaultLatched(both, 'SENSOR')]
    assert (rig.session.board.state, rig.session.board.faults) == (State.FAULT, both)


def test_a_refused_clear_is_not_repeated():
    rig = Rig()
    rig.ready()
    rig.telemetry(state=State.FAULT, faults=BoardFault.SENSOR)
    rig.session.request_clear()
    rig.step()
    assert rig.reply(body='ERR STATE') == []
    assert rig.telemetry(dt=1.0, state=State.FAULT, faults=BoardFault.SENSOR) == []
    assert (rig.session.board.state, rig.session.board.faults) == (State.FAULT, BoardFault.SENSOR)


def test_an_estop_asked_while_the_port_is_down_is_sent_once_it_is_back():
    rig = Rig()
    rig.session.set_wish(armed=True)
    rig.session.request_estop()
    assert rig.step() == []
    rig.session.connected()
    assert [v for _, v, _ in rig.step()] == [Verb.HELLO]
    assert rig.reply()[0][1] is Verb.LIM
    assert rig.reply()[0][1] is Verb.RATE
    assert rig.reply() == [(FIRST_SEQ + 3, Verb.ESTOP, ())]  # before anything else
    assert rig.reply() == []
    assert rig.telemetry(state=State.FAULT, faults=BoardFault.ESTOP) == []  # and not cleared


def test_the_heartbeat_pings_once_per_period_while_nothing_changes():
    rig = Rig()
    rig.ready()
    pings = []
    dt = CONFIG.heartbeat_s / 10
    for i in range(100):  # 1 s
        sent = rig.telemetry(dt=dt, state=State.ARMED) if i % 2 else rig.step(dt)
        if sent:
            assert sent[0][1] is Verb.PING
            pings.append(rig.now)
            rig.reply(dt=0.0)
    gaps = [b - a for a, b in zip(pings, pings[1:])]
    assert len(pings) >= 9 and all(CONFIG.heartbeat_s - 1e-9 <= g < CONFIG.heartbeat_s + dt
                                   for g in gaps), gaps


def test_set_is_sent_only_when_the_wish_changes():
    rig = Rig()
    rig.ready()
    rig.session.set_wish(duty=500, valve=Valve.CLOSED)
    assert rig.step()[0][1:] == (Verb.SET, (500, Valve.CLOSED))
    rig.reply()
    rig.session.set_wish(duty=500, valve=Valve.CLOSED)
    assert rig.telemetry(state=State.ARMED, duty=500, valve=Valve.CLOSED) == []
    rig.session.set_wish(duty=0, valve=Valve.CLOSED)
    assert rig.step()[0][1:] == (Verb.SET, (0, Valve.CLOSED))


def test_a_board_that_disagrees_with_the_model_is_driven_back():
    rig = Rig()
    rig.ready()
    rig.session.set_wish(duty=500, valve=Valve.CLOSED)
    rig.step()
    rig.reply()
    # current telemetry says the outputs are elsewhere: the wish is sent again
    assert rig.telemetry(state=State.ARMED, duty=0)[0][1:] == (Verb.SET, (500, Valve.CLOSED))


def test_disarm_wish_disarms_and_a_link_fault_log_says_how_long_the_host_was_silent():
    rig = Rig()
    rig.ready()
    rig.session.set_wish(armed=False)
    assert rig.step()[0][1] is Verb.DISARM
    reply_dt, silence = 0.001, 0.7
    rig.reply(dt=reply_dt)
    assert rig.step(silence, 'E FAULT 01 LINK')[0][1] is Verb.CLEAR
    log = [e for e in rig.events if isinstance(e, LogRecord) and e.key == 'fault-LINK'][0]
    assert f'last wrote {reply_dt + silence:.3f} s ago' in log.message
    assert rig.session.stats()['tx_gap_max_s'] == pytest.approx(reply_dt + silence)


def test_replies_to_other_seqs_and_garbage_are_counted_not_obeyed():
    rig = Rig()
    rig.ready()
    rig.session.set_wish(duty=300, valve=Valve.CLOSED)
    seq = rig.step()[0][0]
    rig.step(0.001, f'{seq - 1} OK')
    data = b'noise$1 PI' + codec.encode_frame('T 1 2 3')[:-1] + b'\n'
    out = rig.session.step(rig.now, data)
    assert out.frames == []
    counts = rig.session.counts
    assert counts['stray_replies'] == 1 and counts['garbage_bytes'] == 5
    assert counts['resyncs'] == 1 and counts['syntax_errors'] == 1
    assert rig.reply() == []  # the real reply still lands


def test_latency_summary_uses_quantiles():
    rig = Rig()
    rig.ready()
    stats = rig.session.stats()
    assert stats['rtt_ms_p50'] == pytest.approx(1.0)
    assert stats['rtt_ms_max'] == pytest.approx(1.0)


def test_the_link_log_limits_each_key_on_its_own_and_counts_what_it_held():
    class Logger:
        def __init__(self):
            self.lines = []

        def info(self, text):
            self.lines.append(('info', text))

        def warning(self, text):
            self.lines.append(('warning', text))

        def error(self, text):
            self.lines.append(('error', text))

    clock = [0.0]
    logger = Logger()
    log = RateLimitedLog(logger, period_s=30.0, clock=lambda: clock[0])
    for second in range(61):
        clock[0] = float(second)
        log('connect', 'warning', 'cannot open')
        if second == 5:
            log('reset', Level.ERROR, 'board reset')
    assert logger.lines == [('warning', 'cannot open'), ('error', 'board reset'),
                            ('warning', 'cannot open (29 similar messages held back)'),
                            ('warning', 'cannot open (29 similar messages held back)')]


@pytest.mark.parametrize('field, value', [
    ('arm_timeout_ms', codec.ARM_TIMEOUT_MS_RANGE[0] - 1),
    ('max_pressure_pa', codec.LIM_PRESSURE_PA_RANGE[1] + 1),
    ('max_on_ms', codec.LIM_ON_MS_RANGE[0] - 1),
    ('telemetry_hz', 0), ('telemetry_hz', codec.TELEMETRY_HZ_MAX + 1),
    ('max_duty', codec.DUTY_FULL + 1), ('max_pressure_pa', 15000.0),
    ('heartbeat_s', 0.5), ('reply_timeout_s', 0.0)])
def test_a_setting_the_board_would_refuse_is_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        SessionConfig(**{field: value})
    assert SessionConfig(**{field: getattr(SessionConfig(), field)})  # the default is fine


# ---- protocol version 2: pressure targets cut off on the board ------------------------------

def test_a_version_2_board_is_sent_the_target_and_its_cut_off_is_not_undone():
    rig = Rig()
    assert not rig.session.cuts_at_target  # before the handshake
    rig.ready()
    assert rig.session.proto == codec.PROTO_VERSION and rig.session.cuts_at_target
    rig.session.set_wish(duty=800, valve=Valve.CLOSED, target_pa=3000.4)
    assert rig.step() == [(rig.last_answered + 1, Verb.INFLATE, (800, 3000))]
    assert rig.reply() == []
    assert rig.telemetry(state=State.ARMED, duty=800, valve=Valve.CLOSED, target_pa=3000) == []
    assert not rig.session.stopped_at_target
    # the board stopped the pump at the target: the host must not start it again
    assert rig.telemetry(state=State.ARMED, duty=0, valve=Valve.CLOSED, target_pa=3000,
                         pressure_pa=3002) == []
    assert rig.session.stopped_at_target
    assert [v for _, v, _ in rig.step(CONFIG.heartbeat_s)] == [Verb.PING]
    assert rig.reply() == []
    # the owner's own cut-off (HOLD) drops the target: SET, which the board has then
    rig.session.set_wish(duty=0, valve=Valve.CLOSED, target_pa=0)
    assert not rig.session.stopped_at_target
    assert rig.step() == [(rig.last_answered + 1, Verb.SET, (0, Valve.CLOSED))]
    assert rig.reply() == []
    assert rig.telemetry(state=State.ARMED, duty=0, valve=Valve.CLOSED, target_pa=0) == []


def test_a_target_needs_the_pump_on_the_valve_closed_and_stays_within_the_boards_limit():
    rig = Rig()
    rig.ready()
    rig.session.set_wish(duty=800, valve=Valve.VENT, target_pa=3000)
    assert rig.step()[0][1:] == (Verb.SET, (800, Valve.VENT))
    rig.reply()
    rig.session.set_wish(duty=0, valve=Valve.CLOSED)
    assert rig.step()[0][1:] == (Verb.SET, (0, Valve.CLOSED))
    rig.reply()
    rig.session.set_wish(duty=800, target_pa=1e6)  # the board vents at its limit anyway
    assert rig.step()[0][1:] == (Verb.INFLATE, (800, CONFIG.max_pressure_pa))
    for bad in (-1.0, float('nan')):
        with pytest.raises(ValueError, match='target_pa'):
            rig.session.set_wish(target_pa=bad)


def test_an_old_board_refusing_version_2_gets_version_1_and_never_a_target():
    rig = Rig()
    rig.session.set_wish(armed=True, duty=800, valve=Valve.CLOSED, target_pa=3000)
    rig.session.connected()
    assert rig.step() == [(FIRST_SEQ, Verb.HELLO, (2,))]
    assert rig.reply(body='ERR VERSION') == [(FIRST_SEQ + 1, Verb.HELLO, (1,))]
    assert rig.session.counts['protocol_fallbacks'] == 1
    warning = [e for e in rig.events if isinstance(e, LogRecord) and e.key == 'hello']
    assert warning and 'the host does' in warning[0].message
    assert rig.reply()[0][1] is Verb.LIM
    assert not rig.session.cuts_at_target and rig.session.proto == 1
    assert rig.reply()[0][1] is Verb.RATE
    assert rig.reply() == []
    assert rig.telemetry()[0][1:] == (Verb.ARM, (500,))
    # no INFLATE: the pump as commanded, the host cuts it off
    assert rig.reply()[0][1:] == (Verb.SET, (800, Valve.CLOSED))
    assert rig.reply() == []
    assert rig.telemetry(state=State.ARMED, duty=800, valve=Valve.CLOSED) == []
    assert rig.telemetry(state=State.ARMED, duty=0, valve=Valve.CLOSED) != []  # SET again
    assert not rig.session.stopped_at_target
    assert Verb.INFLATE not in {parse(f)[1] for f in rig.sent}
    assert rig.session.stats()['protocol'] == 1


def test_a_new_board_or_a_reconnect_is_offered_version_2_again():
    rig = Rig()
    rig.session.connected()
    rig.step()
    rig.reply(body='ERR VERSION')
    rig.reply()
    assert rig.session.proto == 1
    assert rig.step(0.001, 'E BOOT 2 wormpump 1.1.0 EXT') == [(rig.last()[0], Verb.HELLO, (2,))]
    assert rig.session.proto is None and not rig.session.cuts_at_target
    rig.session.disconnected()
    rig.session.connected()
    assert rig.step()[0][1:] == (Verb.HELLO, (2,))
