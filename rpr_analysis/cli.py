"""What the command-line tools of rpr_analysis share: the one-line error."""

from __future__ import annotations

import sys

__all__ = ["fail"]


def fail(prog: str, message: str, code: int = 2) -> int:
    """Print ``prog: error: message`` on stderr; returns ``code`` (2: bad input, nothing done)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code
