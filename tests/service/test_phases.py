"""The flight's phase machine: every move in the table is accepted, every other one refused."""

from __future__ import annotations

import subprocess
import sys

import pytest

from offboard.service.phases import TRANSITIONS, IllegalTransitionError, Phase, PhaseMachine


def _machine_at(target: Phase) -> PhaseMachine:
    """A machine brought to ``target`` through allowed moves only (breadth-first over the table)."""
    paths: dict[Phase, list[Phase]] = {Phase.CONNECTING: []}
    frontier = [Phase.CONNECTING]
    while frontier:
        nxt = []
        for p in frontier:
            for q in TRANSITIONS[p]:
                if q not in paths:
                    paths[q] = [*paths[p], q]
                    nxt.append(q)
        frontier = nxt
    m = PhaseMachine()
    for q in paths[target]:
        m.to(q)
    return m


def test_every_phase_is_reachable_from_connecting() -> None:
    for phase in Phase:
        if phase is not Phase.DONE:
            assert _machine_at(phase).phase is phase


@pytest.mark.parametrize("start", [p for p in Phase if p is not Phase.DONE])
def test_phase_table_is_enforced_for_every_pair(start: Phase) -> None:
    for new in Phase:
        m = _machine_at(start)
        if new is Phase.DONE or new in TRANSITIONS[start]:
            m.to(new)
            assert m.phase is new and m.history[-1] == (start, new)
        else:
            with pytest.raises(IllegalTransitionError, match=f"{start.value} -> {new.value}"):
                m.to(new)
            assert m.phase is start


def test_done_is_final_and_finish_is_idempotent() -> None:
    m = PhaseMachine()
    m.finish()
    m.finish()
    assert m.phase is Phase.DONE
    for new in Phase:
        if new is not Phase.DONE:
            with pytest.raises(IllegalTransitionError):
                m.to(new)


def test_a_flight_cannot_go_back_from_ending_to_the_trajectory() -> None:
    m = _machine_at(Phase.ENDING)
    with pytest.raises(IllegalTransitionError):
        m.to(Phase.TRAJECTORY)


def test_online_service_does_not_import_the_offline_replication() -> None:
    code = ("import sys, offboard.service.service, offboard.service.runner, offboard.service.step; "
            "bad = [m for m in ('offboard.replicate', 'offboard.simulation', 'offboard.plots', 'sim_bridge') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_control_step_module_has_no_asyncio() -> None:
    code = ("import sys; import offboard.service.step, offboard.service.failsafe, offboard.service.phases, "
            "offboard.service.vehicle_view; sys.exit('asyncio' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, "the control step, failsafe rules, phases or vehicle view import asyncio"
