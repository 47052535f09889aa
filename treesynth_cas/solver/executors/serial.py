"""The starts in this process, one at a time."""

from __future__ import annotations

from ... import interrupt


class Serial:
    """Run the starts in this process, one ``[result]`` after each start."""

    name = "serial"

    def __init__(self, run_one, indices, initializer, initargs):
        self.run_one, self.indices = run_one, indices
        self.initializer, self.initargs = initializer, initargs
        self.cpu = 0.0           # counted by the caller's own process time
        self.workers = 1

    def __iter__(self):
        self.initializer(*self.initargs)
        for i in self.indices:
            interrupt.check()
            yield [self.run_one(i)]

    def drain(self) -> list:
        return []                # every finished start was handed over already

    def close(self) -> None:
        pass
