"""ROS params files (``--params-file``): their structure and which nodes their sections apply to.

rcl reads a params file's structure itself, but says it is wrong only after a log line of
its own, and ignores a section for a node that does not exist without a word (a typo
such as ``/simulater:`` runs with the defaults). :func:`params_file_sections` checks
the structure first and :func:`applies` matches a section's key to a node as rcl does.

Pure Python + PyYAML.
"""

from __future__ import annotations

import os
import re

from cbharl_framework.inputs import InputFileError, read_yaml, short_repr

PARAMETERS_KEY = "ros__parameters"


class ParamsFileError(ValueError):
    """A params file that rcl would refuse or that applies to no node; the message (one line) names it."""


def params_file_sections(path: str | os.PathLike) -> list[str]:
    """The node keys of the params file ``path`` (``/simulator``, ``/**``, ``ns/node``), its structure checked.

    rcl's structure: a mapping of node names, each a mapping holding ``ros__parameters``
    (a mapping) or further name levels (``ns: {node: {ros__parameters: ...}}``, the key ``ns/node``).
    """
    name = os.fspath(path)
    try:
        doc = read_yaml(path)
    except InputFileError as err:
        raise ParamsFileError(str(err)) from None
    if doc is None:
        return []
    if not isinstance(doc, dict):
        raise ParamsFileError(f"{name}: the top level must be a mapping of node names to their {PARAMETERS_KEY}, "
                              f"got a {type(doc).__name__}")  # fmt: skip
    sections: list[str] = []
    pending = [(str(key), value) for key, value in doc.items()]
    while pending:
        key, value = pending.pop(0)
        if not isinstance(value, dict) or not value:
            raise ParamsFileError(f"{name}: {key} = {short_repr(value)} is not allowed: expected a mapping holding "
                                  f"{PARAMETERS_KEY} (a mapping of parameter names to values)")  # fmt: skip
        for sub, inner in value.items():
            if sub == PARAMETERS_KEY:
                if not isinstance(inner, dict):
                    raise ParamsFileError(f"{name}: {key}.{PARAMETERS_KEY} = {short_repr(inner)} is not allowed: "
                                          "expected a mapping of parameter names to values")  # fmt: skip
                sections.append(key)
            else:
                pending.append((f"{key.rstrip('/')}/{sub}", inner))
    return sections


def applies(section: str, node_fqn: str) -> bool:
    """Whether the params-file section ``section`` applies to the node ``node_fqn`` (``/ns/name``), as in rcl.

    A key without a leading ``/`` is absolute all the same; ``*`` matches within one
    name token, ``**`` any number of tokens (``/**`` every node, ``/**/learner`` every learner).
    """
    pattern = ""
    for token in section.strip("/").split("/"):
        if token == "**":
            pattern += "(/[^/]+)*"
        else:
            pattern += "/" + "[^/]*".join(re.escape(part) for part in token.split("*"))
    return re.fullmatch(pattern, node_fqn) is not None
