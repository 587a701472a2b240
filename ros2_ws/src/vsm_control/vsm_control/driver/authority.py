"""The driver's command authority (ROS-free): one holder per resource, as ros2_control's exclusive
command interfaces. Resources: "actuators" (the 3 VSM drives, ActuatorCommand) and "load_unit" (the
control unit's 2 drives, LoadCommand). A source claims a resource with a client id
(vsm_interfaces/srv/CommandAuthority on vsm/command_authority) and names itself in every command
(header.frame_id = client id); the driver obeys only the holder's commands and rejects and counts
every other one.

Takeover rule: a claim is granted when the resource is free, already held by the same client id, or
the holder's claim has lapsed. A claim lapses when its holder has sent nothing (no accepted command,
no renewed claim) for the resource's timeout [s]: for the actuators the command watchdog
(config/driver.yaml command.watchdog_timeout), so a dead claimant frees them as soon as the watchdog
holds its last command; the load unit has no watchdog (its last command stays in force, sent once),
so its claim lapses after authority.claim_grace of silence. A fresh claim has
`grace` [s] (authority.claim_grace) to send its first command (a CLI user's `ros2 topic pub` takes a
second or two to start). A live holder is never taken over: it releases, or falls silent. A lapsed
claim that nobody else has claimed since comes back with its holder's next command (a late command,
e.g. the driver's own executor stalled, is not a takeover); a release or another claim ends that.
Times are the caller's monotonic clock [s].
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

ACTUATORS = "actuators"
LOAD_UNIT = "load_unit"
RESOURCES = (ACTUATORS, LOAD_UNIT)
MAX_CLIENT_ID = 64                 # characters


class AuthorityRejected(ValueError):
    """A command from a source that does not hold the resource's authority; the message says why."""


@dataclass
class Claim:
    holder: str
    deadline: float                # [s] monotonic: the claim lapses after this without news from the holder


def check_client_id(client_id: str) -> str:
    """'' if `client_id` is acceptable, else the reason."""
    if not client_id:
        return "client_id is empty (name the source: it is the header.frame_id of its commands)"
    if len(client_id) > MAX_CLIENT_ID:
        return f"client_id longer than {MAX_CLIENT_ID} characters"
    if not client_id.isprintable() or client_id != client_id.strip():
        return "client_id must be printable, without surrounding white space"
    return ""


class CommandAuthority:
    """Claims of the resources; thread-safe (the executor claims and commands, the publishing
    thread reads the holders)."""

    def __init__(self, timeout: float, grace: float):
        """`timeout`: the actuators' lapse time (the command watchdog) [s]; `grace`: a fresh claim's
        time to its first command, and the load unit's lapse time [s]."""
        self.timeout, self.grace = float(timeout), float(grace)
        self.timeouts = {ACTUATORS: self.timeout, LOAD_UNIT: self.grace}
        self._claims: dict[str, Claim] = {}
        self._lapsed: dict[str, str] = {}       # resource -> the holder whose claim lapsed, unclaimed since
        self._lock = threading.Lock()
        self.rejected = 0              # commands refused because their source is not the holder

    def _live(self, resource: str, now: float) -> Claim | None:
        claim = self._claims.get(resource)
        if claim is not None and now > claim.deadline:
            del self._claims[resource]
            self._lapsed[resource] = claim.holder
            return None
        return claim

    def holder(self, resource: str, now: float) -> str:
        with self._lock:
            claim = self._live(resource, now)
            return "" if claim is None else claim.holder

    def claim(self, client_id: str, resources: tuple[str, ...], now: float) -> tuple[bool, str]:
        """Claim every one of `resources` for `client_id`, or none of them: (granted, message)."""
        bad = check_client_id(client_id)
        if bad:
            return False, bad
        with self._lock:
            taken = [f"{r} held by '{c.holder}'" for r in resources
                     if (c := self._live(r, now)) is not None and c.holder != client_id]
            if taken:
                return False, ("refused: " + "; ".join(taken) + " (a live holder is not taken over: it must "
                               "release, or its claim lapses after its silence: actuators "
                               f"{self.timeout:g} s, load unit {self.grace:g} s)")
            for r in resources:
                self._lapsed.pop(r, None)
                c = self._claims.get(r)
                renewed = c is not None and c.holder == client_id
                self._claims[r] = Claim(client_id, max(now + self.grace, c.deadline) if renewed else now + self.grace)
        return True, f"'{client_id}' holds {', '.join(resources)}"

    def release(self, client_id: str, resources: tuple[str, ...], now: float) -> tuple[bool, str]:
        """Release `resources` held by `client_id` (all of them, or none)."""
        with self._lock:
            foreign = [r for r in resources if (c := self._live(r, now)) is None or c.holder != client_id]
            if foreign:
                return False, (f"refused: '{client_id}' does not hold {', '.join(foreign)} "
                               f"(held by: {', '.join(repr(self._holder(r)) for r in foreign)})")
            for r in resources:
                del self._claims[r]
                self._lapsed.pop(r, None)
        return True, f"'{client_id}' released {', '.join(resources)}"

    def _holder(self, resource: str) -> str:
        c = self._claims.get(resource)
        return "" if c is None else c.holder

    def check(self, resource: str, source: str, now: float) -> None:
        """A command on `resource` from `source` (its header.frame_id): passes, renewing the claim
        for the resource's timeout, or AuthorityRejected (counted)."""
        with self._lock:
            claim = self._live(resource, now)
            if claim is None and self._lapsed.get(resource) == source and source:
                claim = self._claims[resource] = Claim(source, now)      # its lapsed claim, unclaimed since
                del self._lapsed[resource]
            if claim is not None and claim.holder == source:
                claim.deadline = max(claim.deadline, now + self.timeouts[resource])
                return
            self.rejected += 1
        if claim is None:
            raise AuthorityRejected(f"from '{source}': nobody holds the {resource} command authority "
                                    "(claim it on vsm/command_authority, then send with header.frame_id = client id)")
        raise AuthorityRejected(f"from '{source}': the {resource} command authority is held by '{claim.holder}'")

    def clear(self) -> None:
        """Release every claim (deactivate, cleanup)."""
        with self._lock:
            self._claims.clear()
            self._lapsed.clear()
