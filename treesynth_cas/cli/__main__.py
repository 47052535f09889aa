"""``python -m treesynth_cas.cli``: the ``treesynth`` command."""

from . import console

console()
