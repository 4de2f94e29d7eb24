"""What ``PlannerClient`` raises: the service's refusals and the ways an answer does not come.

Plain exceptions, so code that handles them (the CLI's exit codes) needs no Zenoh."""

from __future__ import annotations


class PlannerError(Exception):
    """The service answered with an error; ``code`` is a protocol error code."""

    def __init__(self, code: str, detail: str):
        super().__init__(f"{code}: {detail}")
        self.code = code
        self.detail = detail


class PlannerUnavailable(PlannerError):
    """No neuroplan service answered (not running, or not reachable with these endpoints)."""

    def __init__(self, detail: str):
        super().__init__("unavailable", detail)


class OutcomeTimeout(PlannerError):
    """A write reached the service, which has not said what became of it within the timeout:
    it may still apply it (a large change takes its time), so this is no failure of the
    write, only of the wait."""

    def __init__(self, detail: str):
        super().__init__("timeout", detail)


class SeveralServices(PlannerError):
    """No robot id was given and more than one service answers: which one is meant?"""

    def __init__(self, robots: list[str]):
        super().__init__(
            "ambiguous",
            f"several neuroplan services answer ({', '.join(robots)}): choose one with --robot",
        )
        self.robots = robots
