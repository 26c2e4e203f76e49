"""Masks read ahead in threads (PNG decoding releases the GIL), beside the frames' decoding."""

from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from mirrorfit.io.masks import mask_name, read_mask


def read_masks_ahead(
    folder: str | Path, indices: Iterable[int], threads: int = 2, lookahead: int = 8
) -> Iterator[np.ndarray]:
    """Yield `folder`'s masks for `indices` in order, read by `threads` threads ahead of use."""
    folder = Path(folder)
    indices = iter(indices)
    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        pending: deque = deque()
        for index in indices:
            pending.append(pool.submit(read_mask, folder / mask_name(index)))
            if len(pending) >= lookahead:
                break
        while pending:
            mask = pending.popleft().result()
            nxt = next(indices, None)
            if nxt is not None:
                pending.append(pool.submit(read_mask, folder / mask_name(nxt)))
            yield mask
