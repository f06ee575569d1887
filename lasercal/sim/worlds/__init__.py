"""World files bundled with lasercal (``lasercal simulate`` accepts their names).

``paper_fig11``: the paper's experiment (Fig. 11). Robot at the origin facing +x; another robot,
a cylinder of radius 0.25 m at (1.5, -0.05); an office chair, radius 0.3 m, at (2.7, 1.0); the
target marker at (4.2, 0.3). The robot goes round the first on the left, round the chair on the
right, between the two, to the target.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["bundled_worlds", "world_path"]

_HERE = Path(__file__).resolve().parent


def bundled_worlds() -> list[str]:
    """Names of the bundled worlds.

    Returns
    -------
    list of str

    Examples
    --------
    >>> "paper_fig11" in bundled_worlds()
    True
    """
    return sorted(p.stem for p in _HERE.glob("*.yaml"))


def world_path(name: str) -> Path:
    """Path of a bundled world file.

    Parameters
    ----------
    name : str
        A name from :func:`bundled_worlds`, with or without ``.yaml``.

    Returns
    -------
    Path

    Raises
    ------
    FileNotFoundError
        For an unknown name (the message lists the bundled ones).
    """
    stem = name[:-5] if name.endswith(".yaml") else name
    path = _HERE / f"{stem}.yaml"
    if not path.is_file():
        names = ", ".join(bundled_worlds())
        raise FileNotFoundError(f"no bundled world {name!r}; bundled: {names}")
    return path
