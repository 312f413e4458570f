"""The case base retrieval uses: the hand-written cases of a file and their symmetric images.

``config/cases.yaml`` holds the 34 hand-written cases, all attacking +x; its
header documents the format (metres, field frame, x towards the attacked goal).
:func:`load_case_file` reads and checks such a file (:mod:`cbharl_cbr.case_schema`)
into a :class:`~cbharl_cbr.cases.CaseBase`; :func:`load_case_base` adds the
symmetric images (:func:`cbharl_cbr.symmetry.expand`: paper, section 6, 136 cases,
34 hand-written), by default on :func:`default_case_file`. A bad file raises
:class:`CaseFileError`, one line a mistake.

Pure Python + numpy + PyYAML (``ament_index_python``, when importable, only to
find the installed file).
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from cbharl_cbr.case_schema import CaseFileError, read_cases
from cbharl_cbr.cases import OPPONENTS, ROLE_NAMES, CaseBase, read_only
from cbharl_cbr.symmetry import expand

PACKAGE = "cbharl_cbr"
CASE_FILE_NAME = "cases.yaml"
#: The wrong case base of the paper's section 5 claim, derived from cases.yaml by tools/make_wrong_cases.py.
WRONG_CASE_FILE_NAME = "cases-wrong.yaml"


def default_case_file(name: str = CASE_FILE_NAME) -> pathlib.Path:
    """The shipped case file ``name`` (``cases.yaml``): in the package's source tree, else in its installed share directory.

    The source tree is found from this module's real path (colcon's
    ``--symlink-install`` links the build's package directory to the source);
    the share directory through ``ament_index_python``, if importable.
    Raises ``FileNotFoundError`` naming the places looked at.
    """
    package_dir = pathlib.Path(__file__).resolve().parent.parent
    source = package_dir / "config" / name
    if source.is_file() and (package_dir / "package.xml").is_file():
        return source
    looked = [str(source)]
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        looked.append("the installed share directory (ament_index_python is not importable)")
    else:
        try:
            share = pathlib.Path(get_package_share_directory(PACKAGE)) / "config" / name
        except (LookupError, ValueError) as exc:  # PackageNotFoundError is a KeyError
            looked.append(f"the installed share directory ({exc})")
        else:
            if share.is_file():
                return share
            looked.append(str(share))
    raise FileNotFoundError(f"the case file {name} was not found; looked in: {'; '.join(looked)}")


def _build(cases: list[dict]) -> CaseBase:
    """The case base of checked records (:func:`~cbharl_cbr.case_schema.read_cases`), ball paths padded to the longest."""
    width = max(len(c["ball_path"]) for c in cases)
    padded = [list(c["ball_path"]) + [c["ball_path"][-1]] * (width - len(c["ball_path"])) for c in cases]
    paths = np.array(padded, dtype=float)
    return CaseBase(
        ids=tuple(c["id"] for c in cases),
        descriptions=tuple(c["description"] for c in cases),
        attack_direction=read_only(np.array([c["attack_direction"] for c in cases], dtype=np.int64)),
        ball=read_only(np.array([c["ball"] for c in cases], dtype=float)),
        roles=read_only(np.array([[c["roles"][r] for r in ROLE_NAMES] for c in cases], dtype=float)),
        opponents=read_only(np.array([[c["opponents"][o] for o in OPPONENTS] for c in cases], dtype=float)),
        ball_scope=read_only(np.array([c["scope"]["ball"] for c in cases], dtype=float)),
        opponent_scope=read_only(np.array([[c["scope"][o] for o in OPPONENTS] for c in cases], dtype=float)),
        ball_path=read_only(paths),
        ball_path_length=read_only(np.array([len(c["ball_path"]) for c in cases], dtype=np.int64)),
        sequences=tuple(tuple(c["actions"][r] for r in ROLE_NAMES) for c in cases),
    )


def load_case_file(path: str | os.PathLike) -> CaseBase:
    """The cases of one file, as written (no symmetric images); raises :class:`CaseFileError` on any mistake."""
    return _build(read_cases(path))


def load_case_base(path: str | os.PathLike | None = None) -> CaseBase:
    """The case base retrieval uses: the file's cases (default :func:`default_case_file`) and their images."""
    return expand(load_case_file(default_case_file() if path is None else path))


__all__ = [
    "CASE_FILE_NAME",
    "CaseFileError",
    "WRONG_CASE_FILE_NAME",
    "default_case_file",
    "load_case_base",
    "load_case_file",
]
