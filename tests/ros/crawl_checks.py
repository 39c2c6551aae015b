"""Assertions on what a crawl put on the topics, shared by the in-process and subprocess tests."""
from __future__ import annotations

from worm_msgs.msg import GaitStatus, WormState

GAIT_PHASES = [GaitStatus.INFLATING, GaitStatus.ELONGATED, GaitStatus.DEFLATING,
               GaitStatus.CONTRACTED]


def phase_runs(gait: list[GaitStatus]) -> list[tuple[int, int]]:
    """(cycle, phase) of each run of equal consecutive phases, IDLE dropped."""
    runs: list[tuple[int, int]] = []
    for msg in gait:
        if msg.phase == GaitStatus.IDLE:
            continue
        key = (msg.cycle, msg.phase)
        if not runs or runs[-1][1] != msg.phase:
            runs.append(key)
    return runs


def assert_phase_sequence(gait: list[GaitStatus], cycles: int) -> None:
    """Every cycle went 1 -> 2 -> 3 -> 4, in order, and nothing else happened."""
    runs = phase_runs(gait)
    assert [phase for _, phase in runs] == GAIT_PHASES * cycles, runs
    assert [cycle for cycle, _ in runs] == [c for c in range(cycles) for _ in GAIT_PHASES]


def states_during(states: list[WormState], gait: list[GaitStatus], phase: int,
                  cycle: int) -> list[WormState]:
    """Twin states stamped inside the (first) span of ``phase`` in ``cycle`` on /worm/gait."""
    def stamp(msg) -> int:
        return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    span = [stamp(m) for m in gait if m.phase == phase and m.cycle == cycle]
    assert span, f'phase {phase} of cycle {cycle} never published'
    return [s for s in states if span[0] <= stamp(s) <= span[-1]]


def assert_anchoring_and_progress(states: list[WormState], gait: list[GaitStatus],
                                  cycles: int) -> None:
    """Rear anchored at largest elongation, front anchored when contracted, front advancing."""
    fronts = []
    for cycle in range(cycles):
        elongated = states_during(states, gait, GaitStatus.ELONGATED, cycle)
        contracted = states_during(states, gait, GaitStatus.CONTRACTED, cycle)
        assert elongated and contracted
        assert all(s.rear_anchor == WormState.ANCHOR_ENGAGED for s in elongated)
        assert all(s.front_anchor == WormState.ANCHOR_RELEASED for s in elongated)
        assert all(s.front_anchor == WormState.ANCHOR_ENGAGED for s in contracted)
        fronts.append(contracted[-1].front_position)
    start = states_during(states, gait, GaitStatus.INFLATING, 0)[0].front_position
    steps = [b - a for a, b in zip([start, *fronts], fronts)]
    assert all(step > 1e-3 for step in steps), f'front advanced {steps} m per cycle'
