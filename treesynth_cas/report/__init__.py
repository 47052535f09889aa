"""The designs of a solutions file as one HTML page to look at, compare and choose from
(:mod:`.page`; the 3D view's data: :mod:`.scene`)."""

from .page import report_data, report_html  # noqa: F401


def write_report(path, topology, m: int, poses: dict, solutions: list, title: str,
                 source: str = None, units: str = None, names: dict = None,
                 text: str = None) -> dict:
    """Write the page to ``path`` whole or not at all; ``solutions``: (file entry, joints)
    of each design, with its criteria where known (else taken here).  Returns the page's
    data."""
    from ..criteria import criteria
    from ..files import write_bytes
    for sol, joints, *own in solutions:
        if not sol.get("criteria"):
            sol["criteria"] = criteria(topology, joints, own[0] if own else poses)
    data = report_data(topology, m, poses, solutions, title, source, units, names, text)
    write_bytes(path, report_html(data).encode())
    return data
