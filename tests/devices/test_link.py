"""The shared link-state vocabulary: allowed transitions only, each one logged."""

from __future__ import annotations

import pytest
from structlog.testing import capture_logs

from laserturret.devices.link import TRANSITIONS, LinkState, LinkStateMachine


def test_every_state_has_its_transitions_written_down() -> None:
    assert set(TRANSITIONS) == set(LinkState)
    assert TRANSITIONS[LinkState.CLOSED] == frozenset()
    # Everything can be closed, one way or the other; nothing leaves CLOSED.
    for state in set(LinkState) - {LinkState.CLOSED, LinkState.CLOSING}:
        assert TRANSITIONS[state] & {LinkState.CLOSING, LinkState.CLOSED}, state


def test_a_life_cycle_is_logged_transition_by_transition() -> None:
    seen: list[tuple[LinkState, LinkState, str]] = []
    m = LinkStateMachine("probe", lambda old, new, why: seen.append((old, new, why)))
    with capture_logs() as logs:
        for state in (LinkState.STARTING, LinkState.STREAMING, LinkState.RECONNECTING,
                      LinkState.STREAMING, LinkState.CLOSING, LinkState.CLOSED):
            m.to(state, reason=f"to {state.value}")
        m.to(LinkState.CLOSED)  # already there: nothing happens
    assert [(e["old"], e["new"]) for e in logs] == [
        ("idle", "starting"), ("starting", "streaming"), ("streaming", "reconnecting"),
        ("reconnecting", "streaming"), ("streaming", "closing"), ("closing", "closed")]
    assert all(e["device"] == "probe" for e in logs)
    assert len(seen) == 6 and seen[2] == (LinkState.STREAMING, LinkState.RECONNECTING,
                                          "to reconnecting")


def test_a_transition_not_written_down_is_refused() -> None:
    m = LinkStateMachine("probe")
    with pytest.raises(RuntimeError, match="idle -> streaming"):
        m.to(LinkState.STREAMING)
    m.to(LinkState.STARTING)
    m.to(LinkState.FAILED, "no port")
    assert m.failure == "no port"
    with pytest.raises(RuntimeError, match="failed -> streaming"):
        m.to(LinkState.STREAMING)
