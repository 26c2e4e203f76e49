"""Items read ahead in a thread: decoded video frames, so that ffmpeg's decoding (its own
process; the thread moves its output through the pipe) overlaps the caller's work, rendering
in `composite`, loading a model and computing features in `reconstruct`."""

import queue
import threading
import time
from collections.abc import Iterable, Iterator

_END = object()


class ReadAhead:
    """Iterate `frames` in a background thread, at most `depth` items ahead.

    An exception in the source is raised by the consumer at the point it happened. Use as a
    context manager: leaving the block stops the thread (the source is then closed).
    """

    def __init__(self, frames: Iterable, depth: int = 4):
        self._source = iter(frames)
        self._queue: queue.Queue = queue.Queue(maxsize=max(1, depth))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="decode", daemon=True)
        self.wait_s = 0.0  # time the consumer spent waiting for a frame

    def _put(self, item) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _run(self) -> None:
        try:
            for item in self._source:
                if not self._put((item, None)):
                    break
        except BaseException as exc:  # handed to the consumer
            self._put((_END, exc))
            return
        finally:
            close = getattr(self._source, "close", None)
            if close is not None:
                close()
        self._put((_END, None))

    def __enter__(self) -> "ReadAhead":
        self._thread.start()
        return self

    def __iter__(self) -> Iterator:
        while True:
            t0 = time.perf_counter()
            item, exc = self._queue.get()
            self.wait_s += time.perf_counter() - t0
            if exc is not None:
                raise exc
            if item is _END:
                return
            yield item

    def __exit__(self, *exc) -> None:
        self._stop.set()
        while self._thread.is_alive():
            try:
                self._queue.get_nowait()  # unblock a waiting producer
            except queue.Empty:
                pass
            self._thread.join(timeout=0.05)
