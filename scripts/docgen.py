"""What the doc-generating scripts share: the aircraft they run on, their ``--out`` / ``--only``
arguments, and writing a generated block into a markdown doc between two markers.

Imported by the scripts beside it (``python scripts/<name>.py`` puts this folder on ``sys.path``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The three reference aircraft (assets/aircraft), by file stem.
REFERENCE_NAMES = ("3seg_twin", "5seg_twin", "5seg_vtail")
REFERENCE = [ROOT / "assets" / "aircraft" / f"{n}.toml" for n in REFERENCE_NAMES]
#: Every example aircraft shipped in assets/aircraft (the reference ones and the others).
EXAMPLES = sorted((ROOT / "assets" / "aircraft").glob("*.toml"))
#: The validation set (tests/data/validation).
VALIDATION = sorted((ROOT / "tests" / "data" / "validation").glob("*.toml"))


def doc_parser(description: str, out: Path) -> argparse.ArgumentParser:
    """The arguments every doc script takes.

    Parameters
    ----------
    description : str
        The script's one-line description (``--help``).
    out : Path
        The default output file (``--out``).

    Returns
    -------
    argparse.ArgumentParser
        With ``--out`` (default ``out``) and ``--only NAME ...`` (aircraft file stems); add the
        script's own arguments to it.
    """
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", default=str(out))
    ap.add_argument("--only", nargs="*", help="aircraft file stems (default: all)")
    return ap


def selected(files: list[Path], only: list[str] | None) -> list[Path]:
    """``files`` whose stem is in ``only`` (all of them when ``only`` is empty or None)."""
    return [f for f in files if not only or f.stem in only]


def splice(text: str, block: str, begin: str, end: str) -> str:
    """Put ``block`` between the markers ``begin`` and ``end`` of the markdown ``text``.

    Parameters
    ----------
    text : str
        The document (may be empty).
    block : str
        The generated text, without the markers.
    begin, end : str
        The marker lines (e.g. ``<!-- law-table:begin -->``).

    Returns
    -------
    str
        ``text`` with whatever stood between the markers replaced by ``block``; where the markers
        are missing, ``text`` with the marked block appended.
    """
    if begin in text and end in text:
        pre, rest = text.split(begin, 1)
        _, post = rest.split(end, 1)
        return f"{pre}{begin}\n{block}\n{end}{post}"
    return f"{text}\n{begin}\n{block}\n{end}\n"
