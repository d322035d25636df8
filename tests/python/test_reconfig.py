"""The reconfiguration controller from Python: the re-stall rule, escalation and the
confirmation of regained mobility."""

from __future__ import annotations

import pytest

import wheelleg


def stuck(ctl: wheelleg.ReconfigController, t: float) -> list[str]:
    return [a.kind for a in ctl.on_verdict(wheelleg.Verdict("stuck", t))]


def play_out(ctl: wheelleg.ReconfigController, t: float) -> tuple[float, int]:
    """Ticks every 0.5 s until the controller drives again; returns then and the cycles."""
    cycles = 0
    while ctl.mode != "driving":
        t += 0.5
        cycles += sum(1 for a in ctl.tick(t) if a.kind == "deploy_legs" and a.pose == 0)
        assert t < 10_000.0
    return t, cycles


def stop_time(ctl: wheelleg.ReconfigController, start: float) -> float | None:
    """Stuck verdicts every 0.1 s from `start`: the frame time of the one that stops the wheels."""
    for i in range(100):
        t = start + 0.1 * i
        if "stop_wheels" in stuck(ctl, t):
            return t
    return None


def first_deployment(ctl: wheelleg.ReconfigController) -> float:
    ctl.start(0.0)
    assert stop_time(ctl, 10.0) == pytest.approx(14.0)
    back, cycles = play_out(ctl, 14.0)
    assert cycles == 1
    return back


def test_the_defaults_are_rover_hals() -> None:
    ctl = wheelleg.ReconfigController(wheelleg.Gait.builtin("four-leg"))
    p = ctl.params
    assert p["confirm_stuck_s"] == 4.0
    assert p["escalation_cycles"] == 0
    assert p["restall_window_s"] == 8.0
    assert p["restall_confirm_s"] == 2.0
    assert p["mobility_confirm_s"] == 2.0


def test_a_restall_confirms_sooner_than_the_first_stall() -> None:
    gait = wheelleg.Gait.builtin("four-leg")
    ctl = wheelleg.ReconfigController(gait)
    back = first_deployment(ctl)
    # 5 s after the retraction (the detector's tau), Stuck again: 2 s instead of 4 s.
    assert stop_time(ctl, back + 5.0) == pytest.approx(back + 7.0)
    assert ctl.failed_deployments == 2
    # Off: the whole confirmation time.
    ctl = wheelleg.ReconfigController(gait, restall_window_s=0.0)
    back = first_deployment(ctl)
    assert stop_time(ctl, back + 5.0) == pytest.approx(back + 9.0)


def test_escalation_adds_cycles_after_failed_deployments() -> None:
    ctl = wheelleg.ReconfigController(
        wheelleg.Gait.builtin("four-leg"), confirm_stuck_s=0.0, escalation_cycles=1
    )
    ctl.start(0.0)
    t = 5.0
    played = []
    for _ in range(3):
        assert stuck(ctl, t) == ["stop_wheels"]
        back, cycles = play_out(ctl, t)
        played.append(cycles)
        t = back + 3.0
    assert played == [1, 2, 2]
    assert any("2 leg cycle(s)" in tr["cause"] for tr in ctl.transitions)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"restall_window_s": -1.0}, "restall_window_s"),
        ({"restall_window_s": float("nan")}, "restall_window_s"),
        ({"restall_confirm_s": float("inf")}, "restall_confirm_s"),
        ({"restall_confirm_s": -0.1}, "restall_confirm_s"),
        ({"mobility_confirm_s": -0.5}, "mobility_confirm_s"),
        ({"mobility_confirm_s": float("nan")}, "mobility_confirm_s"),
        ({"mobility_confirm_s": float("inf")}, "mobility_confirm_s"),
        ({"leg_cycles_per_deployment": 3, "escalation_cycles": 2**32 - 1}, "escalation_cycles"),
    ],
)
def test_bad_values_name_the_field(kwargs: dict[str, float], field: str) -> None:
    gait = wheelleg.Gait.builtin("six-leg")
    with pytest.raises(wheelleg.ConfigError, match=field):
        wheelleg.ReconfigController(gait, **kwargs)  # type: ignore[arg-type]


def test_negative_escalation_is_refused() -> None:
    with pytest.raises(OverflowError):
        wheelleg.ReconfigController(wheelleg.Gait.builtin("six-leg"), escalation_cycles=-1)


def verdicts(ctl: wheelleg.ReconfigController, kinds: list[str], start: float) -> float | None:
    """`kinds` at 10 fps from `start`: the frame time of the one that stops the wheels."""
    for i, kind in enumerate(kinds):
        t = start + 0.1 * i
        if "stop_wheels" in [a.kind for a in ctl.on_verdict(wheelleg.Verdict(kind, t))]:
            return t
    return None


def test_one_moving_frame_in_a_restall_is_not_regained_mobility() -> None:
    # Stuck again 5 s after the retraction, with one Moving frame 0.5 s into the run.
    kinds = ["stuck"] * 5 + ["moving"] + ["stuck"] * 94
    gait = wheelleg.Gait.builtin("four-leg")
    ctl = wheelleg.ReconfigController(gait)
    back = first_deployment(ctl)
    assert verdicts(ctl, kinds, back + 5.0) == pytest.approx(back + 7.0)
    assert ctl.failed_deployments == 2
    assert not any("mobility regained" in tr["cause"] for tr in ctl.transitions)
    # With 0 the one frame counted: the count was reset and the re-stall took 4 s.
    ctl = wheelleg.ReconfigController(gait, mobility_confirm_s=0.0)
    back = first_deployment(ctl)
    assert verdicts(ctl, kinds, back + 5.0) == pytest.approx(back + 9.0)
    assert ctl.failed_deployments == 1
    assert any("mobility regained" in tr["cause"] for tr in ctl.transitions)


def test_held_moving_verdicts_reset_the_count() -> None:
    ctl = wheelleg.ReconfigController(wheelleg.Gait.builtin("four-leg"), mobility_confirm_s=1.5)
    back = first_deployment(ctl)
    assert ctl.params["mobility_confirm_s"] == 1.5
    # Moving for 1.4 s, one Unknown frame, Moving again: the run starts over.
    verdicts(ctl, ["moving"] * 15 + ["unknown"] + ["moving"] * 15, back + 5.0)
    assert ctl.failed_deployments == 1
    verdicts(ctl, ["moving"], back + 8.2)
    assert ctl.failed_deployments == 0
    assert "mobility regained after 1 deployment" in ctl.transitions[-1]["cause"]
