"""A small least-recently-used cache with a bound on its entries and on the bytes they hold.

bpy cannot be imported here. The camera pass keeps prepared views, the gather its plans and the
quad prisms their pairs in one of these, keyed by a ``digest``; each is shared by the bake's thread
and the viewport's worker, so every access takes the cache's lock.
"""
from __future__ import annotations

import threading
from collections import OrderedDict


class BoundedCache:
    """At most ``max_items`` entries holding at most ``max_bytes`` together (None: no byte bound);
    the least recently used go first."""

    def __init__(self, max_items: int, max_bytes: int | None = None):
        self.max_items = max_items
        self.max_bytes = max_bytes
        self._entries: OrderedDict = OrderedDict()  # key -> (value, nbytes)
        self._lock = threading.Lock()

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)

    def get(self, key, default=None):
        """The value kept for ``key`` (now the most recently used), or ``default``."""
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                return default
            self._entries.move_to_end(key)
            return entry[0]

    def fits(self, nbytes: int) -> bool:
        """Whether a value of ``nbytes`` may be kept at all."""
        return self.max_bytes is None or nbytes <= self.max_bytes

    def put(self, key, value, nbytes: int = 0) -> bool:
        """Keep ``value`` (of ``nbytes``) as the most recently used, dropping the least recently used
        entries until the bounds hold; False (nothing kept) where it alone is over ``max_bytes``."""
        if not self.fits(nbytes):
            return False
        with self._lock:
            self._entries[key] = (value, nbytes)
            self._entries.move_to_end(key)
            while len(self._entries) > self.max_items or not self.fits(self._held()):
                self._entries.popitem(last=False)
        return True

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()

    def _held(self) -> int:
        return sum(nbytes for _, nbytes in self._entries.values())
