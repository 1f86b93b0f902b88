"""The wheels check's diagnosis: every single and double defect is named from the six signs of
the two spins, and the tie between indistinguishable wirings is reported, not guessed."""

from __future__ import annotations

from host.check.wheels import ALL_WIRINGS, L, R, Wiring, diagnose

HEALTHY = Wiring(False, (1, 1), False, (1, 1))


def test_a_healthy_robot_predicts_the_textbook_signs() -> None:
    assert HEALTHY.predict(R) == (1, 0, 1)  # right spin: right encoder up, left turn (yaw +)
    assert HEALTHY.predict(L) == (0, 1, -1)
    assert diagnose((HEALTHY.predict(R), HEALTHY.predict(L))) == [HEALTHY]


def test_every_single_defect_is_named_alone() -> None:
    singles = [w for w in ALL_WIRINGS if len(w.defects) == 1]
    assert len(singles) == 6
    for w in singles:
        assert diagnose((w.predict(R), w.predict(L))) == [w], w.defects


def test_double_defects_are_named_or_reported_as_a_tie() -> None:
    doubles = [w for w in ALL_WIRINGS if len(w.defects) == 2]
    for w in doubles:
        found = diagnose((w.predict(R), w.predict(L)))
        assert w in found, w.defects
        assert all(len(f.defects) <= 2 for f in found)


def test_signs_no_wiring_can_give_are_not_explained() -> None:
    assert diagnose(((1, 0, 1), (1, 0, -1))) == []  # both spins on the right encoder
