"""The starts in this process, one at a time."""

from __future__ import annotations

from ... import interrupt
from .base import Early, listen_early


class Serial:
    """Run the starts in this process, one ``[result]`` after each start; a running
    start's early roots go to ``on_early(Early([...]))`` as they are reported (from
    inside the start: whatever it raises ends the run there)."""

    name = "serial"

    def __init__(self, run_one, indices, initializer, initargs, on_early=None):
        self.run_one, self.indices = run_one, indices
        self.initializer, self.initargs = initializer, initargs
        self.on_early = on_early
        self.cpu = 0.0           # counted by the caller's own process time
        self.workers = 1

    def __iter__(self):
        self.initializer(*self.initargs)
        if self.on_early is not None:
            listen_early(lambda item: self.on_early(Early([item])))
        try:
            for i in self.indices:
                interrupt.check()
                yield [self.run_one(i)]
        finally:
            listen_early(None)

    def drain(self) -> list:
        return []                # every finished start was handed over already

    def close(self) -> None:
        listen_early(None)       # a run that stopped inside a start: nothing listens now
