"""The simulated vehicle's admin requests (``auv/<id>/sim/admin``, JSON request/reply, ``drivers.wire``)."""

from __future__ import annotations

from typing import Any

from drivers import wire


class SimulatorError(RuntimeError):
    """The simulator refused an admin request, or did not answer."""


def sim_request(session: Any, vehicle_id: str, cmd: str, timeout_s: float = 5.0, **args: Any) -> dict[str, Any]:
    """One admin request to the simulator of ``vehicle_id`` on a zenoh ``session``; returns its reply.

    Raises:
        SimulatorError: refused (with the simulator's reason), an error reply, or no reply in ``timeout_s``.
    """
    replies = session.get(wire.key(vehicle_id, wire.SIM_ADMIN), payload=wire.encode_request(cmd, **args),
                          timeout=timeout_s)
    for reply in replies:
        if reply.ok is None:
            raise SimulatorError(f"sim admin {cmd}: error reply {reply.err.payload.to_string()}")
        answer = wire.decode_json(reply.ok.payload.to_bytes())
        if not answer.get("ok"):
            raise SimulatorError(f"sim admin {cmd} refused: {answer.get('reason')}")
        return answer
    raise SimulatorError(f"sim admin {cmd}: no reply within {timeout_s} s")


class SimulatorClient:
    """Admin requests to one simulated vehicle (``sim-vehicle``) over a shared zenoh session.

    Args:
        session: an open zenoh session that reaches the simulator.
        vehicle_id: the ``<id>`` of ``auv/<id>/sim/admin``.
        timeout_s: how long each request waits, s.
    """

    def __init__(self, session: Any, vehicle_id: str, timeout_s: float = 5.0) -> None:
        self.session, self.vehicle_id, self.timeout_s = session, vehicle_id, timeout_s

    def request(self, cmd: str, **args: Any) -> dict[str, Any]:
        """Any admin request (see ``drivers.wire``); raises ``SimulatorError`` if refused."""
        return sim_request(self.session, self.vehicle_id, cmd, self.timeout_s, **args)

    def status(self) -> dict[str, Any]:
        """The simulator's status (time, scenario, seed, lockstep, ...)."""
        return self.request("status")

    def reset(self, **args: Any) -> dict[str, Any]:
        """Restart at t = 0 (``depth_m=0.2``, ``seed=3``); the reply carries the simulator's status."""
        return self.request("reset", **args)

    def scenario(self, name: str, **overrides: Any) -> dict[str, Any]:
        """Switch scenario, with dotted-key overrides: ``scenario("disturbed", **{"mismatch.thrust_scale": 0.8})``."""
        return self.request("scenario", name=name, set=overrides) if overrides else self.request("scenario", name=name)

    def seed(self, seed: int) -> dict[str, Any]:
        """Reseed the simulator's noise."""
        return self.request("seed", seed=seed)

    def pause(self) -> dict[str, Any]:
        """Stop simulated time."""
        return self.request("pause")

    def resume(self) -> dict[str, Any]:
        """Restart simulated time."""
        return self.request("resume")
