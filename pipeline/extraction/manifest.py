"""Choosing the bags to extract: exactly those the acquisition's `manifest.json` lists, or, without a
manifest (a folder of real bags), every bag found."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pipeline.bags.names import MANIFEST, PARTIAL_SUFFIX, find_bags, find_empty_folders
from pipeline.extraction.ledger import BagLedger
from pipeline.runtime.errors import BagError, InputFileError, NoUsableInputError


def _warn(line: str) -> None:
    print(line, file=sys.stderr)


def read_manifest(path: Path) -> tuple[list[str], int | None]:
    """The bag names an acquisition's `manifest.json` lists, and how many it planned (None when it does
    not say). Anything else than `{"bags": [{"name": ...}, ...], "planned": N, ...}` is an
    InputFileError naming the file and what is wrong: extraction never guesses which bags are meant."""
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not valid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise InputFileError(path, f"expected a JSON object, found {type(manifest).__name__}")
    entries = manifest.get("bags")
    if not isinstance(entries, list):
        raise InputFileError(path, "missing or not a list", field="bags")
    names: list[str] = []
    for i, entry in enumerate(entries):
        name = entry.get("name") if isinstance(entry, dict) else None
        if not isinstance(name, str) or not name or Path(name).name != name or name in (".", ".."):
            raise InputFileError(path, f"entry {i} has no bag folder name (got {entry!r:.80})",
                                 field=f"bags[{i}].name")
        if name in names:
            raise InputFileError(path, f"bag {name!r} is listed twice", field=f"bags[{i}].name")
        names.append(name)
    planned = manifest.get("planned")
    if planned is not None and (isinstance(planned, bool) or not isinstance(planned, int) or planned < 0):
        raise InputFileError(path, f"expected a count of bags, found {planned!r:.80}", field="planned")
    return names, planned


def bags_to_read(input_dir: Path, ledger: BagLedger) -> list[Path]:
    """The bags to extract. With the acquisition's manifest: exactly those it lists (a listed bag
    missing on disk is skipped with the reason; bags it does not list are kept from an earlier plan
    and counted, not used). Without one (a folder of real bags): every bag found, and each folder
    holding no bag is named and skipped. Either way in name order."""
    for partial in sorted(input_dir.glob(f".*{PARTIAL_SUFFIX}")):
        ledger.skipped[partial.name] = "partial bag: its writer has not finished (or was killed)"
    found = find_bags(input_dir)
    manifest = input_dir / MANIFEST
    if not manifest.exists():
        for folder in find_empty_folders(input_dir):
            reason = "empty folder: no bag in it (no .bag, .mcap, .db3 or ROS 2 metadata.yaml)"
            ledger.skip(str(folder.relative_to(input_dir)), BagError(folder, reason), _warn)
        return found
    names, planned = read_manifest(manifest)
    if not names:
        raise NoUsableInputError(f"{manifest}: lists no bag; run the acquire stage first")
    if planned is not None and len(names) < planned:
        _warn(f"extract: warning: {manifest} lists {len(names)} of {planned} planned bags: the acquisition "
              "is unfinished; extracting the bags it lists")
    # In name order, as `find_bags` gives them without a manifest: the dataset (bag order, and so the
    # seeded split) is the same whether or not the folder carries the acquisition's manifest.
    listed = sorted(input_dir / name for name in names)
    unlisted = set(found) - set(listed)
    ledger.not_in_manifest = [str(p.relative_to(input_dir)) for p in found if p in unlisted]
    if unlisted:
        _warn(f"extract: {len(unlisted)} bags in {input_dir} are not listed in {manifest.name}: kept from an "
              "earlier plan, not used")
    present = []
    for path in listed:
        if path.exists():
            present.append(path)
        else:
            ledger.skip(path.name, BagError(path, f"listed in {manifest.name} but not on disk"), _warn)
    return present
