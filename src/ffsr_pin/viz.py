"""Meshcat live view and self-contained HTML playback (being written)."""

from __future__ import annotations

from typing import Any


def export_html(result: Any, path: Any, *, robot: Any = None, **options: Any) -> Any:
    raise NotImplementedError("HTML playback is not implemented yet")
