"""The flights shipped with the package (``data/ojf-2016-07``: see its README.md for provenance
and licence)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["DATASET", "data_dir", "shipped_flights", "shipped_log_paths"]

#: Folder of the shipped campaign under ``delfly_gym/flightlogs/data``.
DATASET = "ojf-2016-07"


def data_dir() -> Path:
    """Folder holding the shipped ``NAME.log.gz`` / ``NAME.data.gz`` and their README.md."""
    try:
        root = resources.files(__package__) / "data" / DATASET
        path = Path(str(root))
        if path.is_dir():
            return path
    except (ModuleNotFoundError, TypeError):  # pragma: no cover - exotic loaders
        pass
    return Path(__file__).resolve().parent / "data" / DATASET


def shipped_log_paths() -> list[Path]:
    """Paths of the shipped ``.log.gz`` files, sorted by flight name (= start time)."""
    return sorted(data_dir().glob("*.log.gz"))


def shipped_flights() -> dict[str, Path]:
    """Shipped flights: name (``16_07_11__20_19_38``) -> path of its ``.log.gz``."""
    return {p.name[: -len(".log.gz")]: p for p in shipped_log_paths()}


def resolve_log(log: str | Path) -> Path:
    """An existing ``.log`` path as given; else the path of the shipped flight of that name
    (``16_07_13__09_58_39``, also with ``.log`` or ``.log.gz``); else the path as given (for the
    reader to report)."""
    path = Path(log)
    if path.exists():
        return path
    name = path.name
    for suffix in (".log.gz", ".log"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    shipped = shipped_flights()
    if str(log) == path.name and name in shipped:  # a bare name, no folder
        return shipped[name]
    return path
