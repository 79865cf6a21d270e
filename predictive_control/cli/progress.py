"""A progress bar over simulated time (tqdm on stderr)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from tqdm import tqdm

BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]"


@contextlib.contextmanager
def progress_bar(
    label: str, total_s: float, disable: bool = False
) -> Iterator[Callable[[float], None]]:
    """Yield a callback that advances a bar to the simulated time t [s]."""
    bar = tqdm(
        total=round(total_s, 3),
        desc=label,
        unit="s",
        unit_scale=False,
        bar_format=BAR_FORMAT,
        disable=disable,
        leave=False,
    )

    def advance(t: float) -> None:
        bar.update(max(0.0, round(t, 3) - bar.n))

    try:
        yield advance
    finally:
        bar.close()
