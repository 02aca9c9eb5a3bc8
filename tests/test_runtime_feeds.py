"""Feed readers: frames arrive in step, a closed feed's reader thread is gone (a daemon thread left inside the
decoder at interpreter exit aborts the process), an erroring or ending feed is dropped while the others go on."""
from __future__ import annotations

import threading
import time

import numpy as np

from towerkit.runtime.feeds import FeedSet, ThreadedFeed


class SlowSource:
    """Endless frames that take a little while each, like a decoder; records whether release() ran."""

    def __init__(self, size=(8, 6), delay_s=0.01, fail_at=None, end_at=None):
        self.size, self.delay_s, self.fail_at, self.end_at = size, delay_s, fail_at, end_at
        self.count = 0
        self.released = False

    def read(self):
        time.sleep(self.delay_s)
        self.count += 1
        if self.fail_at is not None and self.count >= self.fail_at:
            raise OSError("decoder broke")
        if self.end_at is not None and self.count > self.end_at:
            return False, None
        return True, np.full((self.size[1], self.size[0], 3), self.count % 256, np.uint8)

    def release(self):
        self.released = True


def test_close_joins_the_reader_thread_and_releases_the_source():
    source = SlowSource()
    feed = ThreadedFeed("cam", source, buffer=2)
    kind, frame = feed.next(2.0)
    assert kind == "frame" and frame.shape == (6, 8, 3)
    feed.close()
    assert not any(t.name == "feed-cam" and t.is_alive() for t in threading.enumerate())
    assert source.released


def test_feedset_drops_a_failing_camera_and_goes_on_with_the_other():
    messages: list[str] = []
    good, bad = SlowSource(end_at=6), SlowSource(fail_at=3)
    feeds = FeedSet({"a": ThreadedFeed("a", good), "b": ThreadedFeed("b", bad)}, fps=25.0,
                    sizes={"a": (8, 6), "b": (8, 6)}, notify=messages.append)
    sets = list(feeds)
    assert [s.frame_index for s in sets] == list(range(6))
    assert set(sets[0].images) == {"a", "b"} and set(sets[-1].images) == {"a"}
    assert "b" in feeds.dropped and "decoder broke" in feeds.dropped["b"]
    assert any("camera b dropped at frame 2" in m for m in messages)
    assert not any(t.name.startswith("feed-") and t.is_alive() for t in threading.enumerate())
