"""One operator in control: the lease rules (pure, times explicit)."""

from __future__ import annotations

from groundstation.runtime.control_lease import Client, ControlLease, tag_of

A, B = Client("a" * 32, "alice@ship"), Client("b" * 32, "bob@shore")


def test_the_first_client_to_command_takes_control_and_the_others_only_watch() -> None:
    lease = ControlLease(lease_s=3.0)
    assert lease.check(A, "arm", 0.0) is None and lease.current(0.0) == A
    refusal = lease.check(B, "arm", 1.0)
    assert refusal is not None and "alice@ship is in control" in refusal and lease.refused == 1
    for cmd in ("set_gains", "nudge", "pilot", "disarm", "shutdown", "set_reference"):
        assert lease.check(B, cmd, 1.0) is not None


def test_estop_and_status_are_obeyed_from_anyone() -> None:
    lease = ControlLease()
    lease.check(A, "arm", 0.0)
    assert lease.check(B, "estop", 0.5) is None and lease.check(B, "status", 0.5) is None
    assert lease.current(0.5) == A


def test_a_take_over_asks_the_holder_who_hands_over_or_refuses() -> None:
    lease = ControlLease(confirm_s=10.0)
    lease.take(A, False, 0.0)
    ok, reason = lease.take(B, False, 1.0)
    assert not ok and "alice@ship" in reason and "force" in reason
    ok, reason = lease.take(B, True, 1.0)
    assert ok and "asked alice@ship" in reason and lease.current(1.0) == A
    assert lease.view(1.0)["request"]["by"] == "bob@shore"
    assert not lease.answer(B, True, 1.5)[0]  # only the holder answers
    assert lease.answer(A, False, 2.0)[0] and lease.current(2.0) == A and "refused" in lease.previous
    lease.take(A, False, 2.5)  # alice's client renews
    lease.take(B, True, 3.0)
    assert lease.answer(A, True, 3.5)[0] and lease.current(3.5) == B and "handed over" in lease.previous
    assert lease.check(A, "arm", 3.6) is not None


def test_an_unanswered_take_over_is_granted_after_the_confirmation_time() -> None:
    lease = ControlLease(lease_s=3.0, confirm_s=10.0)
    lease.take(A, False, 0.0)
    lease.take(B, True, 1.0)
    for t in (2.0, 4.0, 6.0, 8.0, 10.0):
        lease.take(A, False, t)  # alice's client renews, her operator does not answer
    assert lease.current(10.9) == A and lease.current(11.0) == B and "no answer" in lease.previous


def test_release_hands_control_to_a_pending_request() -> None:
    lease = ControlLease()
    lease.take(A, False, 0.0)
    lease.take(B, True, 0.5)
    assert lease.release(A, 1.0)[0] and lease.current(1.0) == B


def test_a_lease_not_renewed_lapses_and_a_renewal_keeps_it() -> None:
    lease = ControlLease(lease_s=3.0)
    lease.take(A, False, 0.0)
    lease.take(A, False, 2.5)  # renewal
    assert lease.check(B, "arm", 5.0) is not None
    assert lease.check(B, "arm", 5.6) is None and lease.current(5.6) == B
    assert "lapsed" in lease.previous


def test_release_frees_control_and_only_the_holder_may_release() -> None:
    lease = ControlLease()
    lease.take(A, False, 0.0)
    assert not lease.release(B, 0.1)[0]
    assert lease.release(A, 0.2)[0] and lease.current(0.2) is None


def test_the_view_shows_the_name_and_tag_never_the_secret_id() -> None:
    lease = ControlLease()
    lease.take(A, False, 0.0)
    view = lease.view(1.0)
    assert view["holder"] == "alice@ship" and view["tag"] == tag_of(A.id) and A.id not in str(view)
    assert 1.9 < view["expires_in_s"] <= 2.0
