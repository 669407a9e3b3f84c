"""Demo state machines: only the allowed transitions, each logged, timed and told."""

from __future__ import annotations

from enum import Enum

import pytest

from laserturret.runtime.demos import follow_trajectory, go_to_goal
from laserturret.runtime.demos.machine import StateMachine, Transition


class S(Enum):
    A = "a"
    B = "b"
    C = "c"


def test_transitions_follow_the_table_and_are_kept() -> None:
    now = [0]
    seen: list[Transition] = []
    m = StateMachine("demo", S.A, {S.A: {S.B}, S.B: {S.A, S.C}}, clock_ns=lambda: now[0],
                     listeners=[seen.append])
    now[0] = 2_000_000_000
    m.go(S.B, why="button")
    now[0] = 2_500_000_000
    m.go(S.A)
    now[0] = 3_000_000_000
    m.go(S.B)
    now[0] = 4_000_000_000
    with pytest.raises(RuntimeError, match="b -> b"):
        m.go(S.B)
    assert [t.new for t in m.history] == ["a", "b", "a", "b"]
    assert seen[0].info == {"why": "button"} and seen[0].old == "a"
    assert m.phases_s() == {"a": 2.5, "b": 1.5}


@pytest.mark.parametrize("module", [go_to_goal, follow_trajectory])
def test_every_state_is_reachable_and_done_is_final(module: object) -> None:
    table = module.TRANSITIONS  # type: ignore[attr-defined]
    states = list(module.State)  # type: ignore[attr-defined]
    reached, todo = {states[0]}, [states[0]]
    while todo:
        for nxt in table[todo.pop()]:
            if nxt not in reached:
                reached.add(nxt)
                todo.append(nxt)
    assert reached == set(states)
    assert table[module.State.DONE] == set()  # type: ignore[attr-defined]
