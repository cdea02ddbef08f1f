"""Which topics ``pam-arm record`` takes besides the named ones: ``-a``, ``-e`` and ``-x``, as ``ros2 bag record``."""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import re
from typing import Optional

__all__ = ["TopicSelection", "regex_argument"]


@dataclass(frozen=True)
class TopicSelection:
    """Which graph topics to record besides the named ones, as ``ros2 bag record`` selects them.

    Every topic (``-a``), those whose fully qualified name matches ``regex`` (``-e``, Python
    ``re.search``), minus those matching ``exclude`` (``-x``, which also drops named ones).
    """

    all: bool = False
    regex: Optional[str] = None
    exclude: Optional[str] = None

    def wants(self, name: str) -> bool:
        """Whether ``name`` (fully qualified), not named on the command line, is recorded."""
        return (self.all or (self.regex is not None and re.search(self.regex, name) is not None)) and self.keeps(name)

    def keeps(self, name: str) -> bool:
        """Whether ``name`` escapes ``exclude``."""
        return self.exclude is None or re.search(self.exclude, name) is None


def regex_argument(text: str) -> str:
    """Argparse type of ``-e``/``-x``: a valid regular expression."""
    try:
        re.compile(text)
    except re.error as exc:
        raise argparse.ArgumentTypeError(f"invalid regular expression {text!r}: {exc}") from None
    return text
