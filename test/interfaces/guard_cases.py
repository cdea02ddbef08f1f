"""What the CommandGuard tests share: limits [Pa gauge], timeout [s] and a guard built on them."""

from __future__ import annotations

from pam_interfaces.runtime.command_guard import CommandGuard

P_MIN = 5.0e4
P_MAX = 5.0e5
P0 = 2.5e5
TIMEOUT = 0.1


def make_guard(n: int = 2, safe_state: str = "hold", **kw: object) -> CommandGuard:
    """Return a guard of ``n`` joints on these limits and timeout (``kw`` passed on)."""
    return CommandGuard(n, P_MIN, P_MAX, P0, TIMEOUT, safe_state, **kw)  # type: ignore[arg-type]
