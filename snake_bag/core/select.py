"""Which topics a recorder records or a player plays: explicit names, a regex, exclusions, hidden topics."""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from snake_bag import BagError


def _compile(pattern: str, what: str) -> re.Pattern | None:
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise BagError(f"{what} {pattern!r} is not a valid regular expression: {exc}") from None


@dataclass
class TopicFilter:
    """topics: exact names (empty = all); regex / exclude_regex: full-match patterns; exclude: exact names."""

    topics: list[str] = field(default_factory=list)
    regex: str = ""
    exclude: list[str] = field(default_factory=list)
    exclude_regex: str = ""
    include_hidden: bool = False

    def __post_init__(self) -> None:
        self.topics = [t for t in self.topics if t]
        self.exclude = [t for t in self.exclude if t]
        for name in self.topics + self.exclude:
            if not name.startswith("/"):
                raise BagError(f"topic name {name!r} must be absolute (start with '/')")
        self._regex = _compile(self.regex, "regex")
        self._exclude_regex = _compile(self.exclude_regex, "exclude regex")

    def __call__(self, name: str) -> bool:
        if name in self.exclude or (self._exclude_regex and self._exclude_regex.fullmatch(name)):
            return False
        if self.topics and name in self.topics:
            return True
        if not self.include_hidden and any(part.startswith("_") for part in name.split("/")):
            return False
        if self._regex is not None:
            return bool(self._regex.fullmatch(name))
        return not self.topics
