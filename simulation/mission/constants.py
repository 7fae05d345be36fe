"""Mission status strings."""

from __future__ import annotations

STATUS_REACHED = "reached"
STATUS_EXPLORED = "explored"
STATUS_UNREACHABLE = "unreachable"
STATUS_CHAIN_LIMIT = "chain-limit"
STATUS_EXPLORED_IN_REACH = "explored-in-reach"
STATUS_TIMEOUT = "timeout"
STATUS_RUNNING = "running"
