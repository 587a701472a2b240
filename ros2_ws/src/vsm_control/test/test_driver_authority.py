"""The driver's command authority (vsm_control.driver.authority), ROS-free: one holder per
resource, claims all-or-nothing, no takeover of a live holder, a silent holder's claim lapses after
the watchdog timeout (a fresh claim after the grace), only the holder releases, rejections counted."""
from __future__ import annotations

import pytest

from vsm_control.driver.authority import (ACTUATORS, LOAD_UNIT, MAX_CLIENT_ID, AuthorityRejected,
                                          CommandAuthority)

TIMEOUT, GRACE = 0.1, 2.0      # [s] watchdog, first-command grace


@pytest.fixture
def auth():
    return CommandAuthority(TIMEOUT, GRACE)


def test_a_claim_makes_the_holder_and_refuses_everybody_else(auth):
    assert auth.claim("ctrl", (ACTUATORS,), 0.0)[0]
    assert auth.holder(ACTUATORS, 0.0) == "ctrl" and auth.holder(LOAD_UNIT, 0.0) == ""
    auth.check(ACTUATORS, "ctrl", 0.01)
    with pytest.raises(AuthorityRejected, match="held by 'ctrl'"):
        auth.check(ACTUATORS, "intruder", 0.01)
    with pytest.raises(AuthorityRejected, match="nobody holds the load_unit"):
        auth.check(LOAD_UNIT, "ctrl", 0.01)
    assert auth.rejected == 2
    ok, message = auth.claim("intruder", (ACTUATORS,), 0.02)
    assert not ok and "held by 'ctrl'" in message
    assert auth.holder(ACTUATORS, 0.02) == "ctrl"


def test_claims_are_all_or_nothing(auth):
    assert auth.claim("demo", (LOAD_UNIT,), 0.0)[0]
    ok, message = auth.claim("tool", (ACTUATORS, LOAD_UNIT), 0.1)
    assert not ok and "load_unit held by 'demo'" in message
    assert auth.holder(ACTUATORS, 0.1) == ""                 # not half-granted


def test_a_silent_holder_lapses_after_the_watchdog_and_a_fresh_claim_after_the_grace(auth):
    assert auth.claim("ctrl", (ACTUATORS,), 0.0)[0]
    assert auth.holder(ACTUATORS, GRACE - 0.01) == "ctrl"   # the first command may take the grace
    last = 0.0
    for last in (1.0, 1.95, 2.04, 2.12, 2.2):                # each command renews, beyond the grace too
        auth.check(ACTUATORS, "ctrl", last)
    assert auth.holder(ACTUATORS, last + TIMEOUT - 1e-3) == "ctrl"
    assert not auth.claim("other", (ACTUATORS,), last + TIMEOUT - 1e-3)[0]
    # Silent for more than the watchdog: the claim lapses, the next claimant gets it.
    assert auth.holder(ACTUATORS, last + TIMEOUT + 1e-3) == ""
    assert auth.claim("other", (ACTUATORS,), last + TIMEOUT + 2e-3)[0]
    with pytest.raises(AuthorityRejected):
        auth.check(ACTUATORS, "ctrl", last + TIMEOUT + 3e-3)


def test_a_lapsed_claim_nobody_took_comes_back_with_its_holders_next_command(auth):
    """A late command (the driver's executor stalled past the watchdog) is not a takeover; once
    another source has claimed, or the holder released, it is."""
    assert auth.claim("ctrl", (ACTUATORS,), 0.0)[0]
    auth.check(ACTUATORS, "ctrl", 0.1)
    assert auth.holder(ACTUATORS, 0.1 + GRACE + 0.5) == ""          # lapsed
    with pytest.raises(AuthorityRejected):
        auth.check(ACTUATORS, "other", GRACE + 0.6)
    auth.check(ACTUATORS, "ctrl", GRACE + 0.7)                        # back, nobody claimed meanwhile
    assert auth.holder(ACTUATORS, GRACE + 0.7) == "ctrl"
    assert auth.holder(ACTUATORS, GRACE + 0.7 + TIMEOUT + 1e-3) == ""
    assert auth.claim("other", (ACTUATORS,), GRACE + 1.0)[0]          # another claim ends the way back
    assert auth.release("other", (ACTUATORS,), GRACE + 1.1)[0]
    with pytest.raises(AuthorityRejected):
        auth.check(ACTUATORS, "ctrl", GRACE + 1.2)

    fresh = CommandAuthority(TIMEOUT, GRACE)
    assert fresh.claim("cli", (ACTUATORS,), 0.0)[0]
    assert fresh.holder(ACTUATORS, GRACE + 1e-3) == ""       # never commanded: lapses after the grace


def test_the_load_unit_claim_lapses_after_the_grace_of_silence(auth):
    """The load unit has no command watchdog (a LoadCommand stays in force): its holder may be silent
    for the grace, not only the watchdog timeout."""
    assert auth.claim("demo", (LOAD_UNIT,), 0.0)[0]
    auth.check(LOAD_UNIT, "demo", 0.5)
    assert auth.holder(LOAD_UNIT, 0.5 + GRACE - 1e-3) == "demo"
    assert auth.holder(LOAD_UNIT, 0.5 + GRACE + 1e-3) == ""


def test_only_the_holder_releases(auth):
    assert auth.claim("ctrl", (ACTUATORS, LOAD_UNIT), 0.0)[0]
    ok, message = auth.release("intruder", (ACTUATORS,), 0.01)
    assert not ok and "does not hold actuators" in message
    assert auth.release("ctrl", (ACTUATORS,), 0.02)[0]
    assert auth.holder(ACTUATORS, 0.02) == "" and auth.holder(LOAD_UNIT, 0.02) == "ctrl"
    assert auth.claim("intruder", (ACTUATORS,), 0.03)[0]     # free after the release, at once
    auth.clear()
    assert auth.holder(LOAD_UNIT, 0.03) == "" and auth.holder(ACTUATORS, 0.03) == ""


@pytest.mark.parametrize("client_id, reason", [("", "empty"), (" ctrl", "white space"), ("a\nb", "printable"),
                                               ("x" * (MAX_CLIENT_ID + 1), "longer than")])
def test_bad_client_ids_are_refused(auth, client_id, reason):
    ok, message = auth.claim(client_id, (ACTUATORS,), 0.0)
    assert not ok and reason in message
    assert auth.holder(ACTUATORS, 0.0) == ""
