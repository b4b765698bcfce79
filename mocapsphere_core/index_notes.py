"""The notes an index summary prints after its counts (CLI and browser alike): files not read,
by reason, and files whose motion contradicts their frame rate."""

from __future__ import annotations

from .discover import describe_skipped
from .framerate import describe_contradiction, library_rate_contradictions


def index_notes(index) -> list[tuple[str, str]]:
    """``[(level, text)]`` with level ``"info"`` (files not read) or ``"warning"`` (frame rates)."""
    notes = [("info", f"not read: {line}") for line in describe_skipped(index.skipped)]
    notes += [("warning", f"frame rate: {describe_contradiction(c)}") for c in library_rate_contradictions(index)]
    return notes
