"""Progress bars for long work: count, rate and ETA on stderr."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Never, TypeVar

from tqdm import tqdm

T = TypeVar("T")


def progress(items: Iterable[T], total: int | None, desc: str, unit: str) -> Iterator[T]:
    """Wrap `items` in a bar showing `unit`s done, `unit`s/s and the ETA."""
    yield from tqdm(items, total=total, desc=desc, unit=unit, mininterval=1.0, dynamic_ncols=True)


def bar(total: int | None, desc: str, unit: str) -> tqdm[Never]:
    """A manual bar, for work whose unit of progress is not one loop item (e.g. frames of bags)."""
    return tqdm(total=total, desc=desc, unit=unit, mininterval=1.0, dynamic_ncols=True)
