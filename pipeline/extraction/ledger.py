"""The bag ledger: which bags extraction used, skipped (with the reason), dropped as duplicates, or
found on disk but not in the manifest."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pipeline.runtime.errors import BagError


@dataclass
class BagLedger:
    """Which bags were used, skipped (with the reason) or dropped as duplicates."""

    names: list[str] = field(default_factory=list)
    hashes: list[str] = field(default_factory=list)
    families: list[str] = field(default_factory=list)
    groups: list[str] = field(default_factory=list)  # the world or recording session (extraction.splits)
    skipped: dict[str, str] = field(default_factory=dict)
    duplicates: dict[str, str] = field(default_factory=dict)  # bag -> the bag it duplicates
    by_hash: dict[str, str] = field(default_factory=dict)
    not_in_manifest: list[str] = field(default_factory=list)  # on disk, kept from an earlier plan, unused
    small_images: dict[str, dict[str, Any]] = field(default_factory=dict)  # bag -> topic, recorded size

    def skip(self, name: str, exc: BagError, write: Callable[[str], None]) -> None:
        """Record a bag that cannot be used, and say so in one line."""
        self.skipped[name] = exc.reason
        write(f"extract: skipping {exc}")

    def counts(self) -> dict[str, Any]:
        """The `bags` entries of the metrics that the stage's report does not write itself."""
        return {"not_in_manifest": len(self.not_in_manifest), "not_in_manifest_names": self.not_in_manifest,
                "small_images": self.small_images}

    def use(self, name: str, digest: str, family: str, group: str) -> None:
        self.names.append(name)
        self.hashes.append(digest)
        self.families.append(family)
        self.groups.append(group)
        self.by_hash[digest] = name
