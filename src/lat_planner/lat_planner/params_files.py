"""What a ROS 2 parameter file given with ``--params-file`` says about one node.

rcl applies a file's section only where its key matches the node's fully qualified
name (``/**`` any namespace and node, ``/**/lat_planner`` that node in any namespace,
``*`` one name) and ignores the others in silence: a file whose only key is mistyped
(``/**/lat_planer``) starts the node on its defaults, with no word. The planner node
checks its files with :func:`check_params_files` (such a file is refused in one line
naming it and its keys) and names the file an unknown parameter came from
(:func:`files_defining`). No ROS: the files are YAML, read here with PyYAML.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from lat_planner.errors import ParameterError

__all__ = ["check_params_files", "files_defining", "key_matches", "params_files"]

PARAMS_KEY = "ros__parameters"


def params_files(argv: Sequence[str]) -> list[Path]:
    """The files named by ``--params-file FILE`` in a command line, in order."""
    return [Path(argv[i + 1]) for i, arg in enumerate(argv[:-1]) if arg == "--params-file"]


def key_matches(key: str, fully_qualified_name: str) -> bool:
    """Whether a params file's section key applies to the node (rcl's rule: ``/**``
    stands for any number of names, ``*`` for one; a key without a leading slash is
    taken from the root)."""
    pattern = key if key.startswith("/") else f"/{key}"
    parts = []
    for token in pattern.strip("/").split("/"):
        if token == "**":
            parts.append(r"(?:/[^/]+)*")
        else:
            parts.append("/" + re.escape(token).replace(r"\*", "[^/]+"))
    return re.fullmatch("".join(parts), fully_qualified_name) is not None


def _sections(path: Path) -> dict[str, dict[str, object]]:
    """A params file's sections: key -> its ``ros__parameters`` (ParameterError if the
    file is not one)."""
    import yaml

    try:
        content = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ParameterError(f"params file {path}: {err.strerror or err}") from err
    except yaml.YAMLError as err:
        why = " ".join(str(err).split())
        raise ParameterError(f"params file {path} is not YAML: {why}") from err
    if not isinstance(content, dict):
        raise ParameterError(f"params file {path}: not a mapping of node names to parameters")
    sections: dict[str, dict[str, object]] = {}
    for key, value in content.items():
        parameters = value.get(PARAMS_KEY) if isinstance(value, dict) else None
        sections[str(key)] = parameters if isinstance(parameters, dict) else {}
    return sections


def check_params_files(files: Sequence[Path], fully_qualified_name: str) -> None:
    """ParameterError for the first file none of whose sections applies to the node."""
    for path in files:
        keys = list(_sections(path))
        if not any(key_matches(key, fully_qualified_name) for key in keys):
            raise ParameterError(
                f"params file {path} has no section for this node {fully_qualified_name} "
                f"(its keys: {', '.join(keys) or 'none'}), so none of it would apply: use "
                f"/** or {fully_qualified_name}"
            )


def files_defining(files: Sequence[Path], names: Sequence[str]) -> dict[str, Path]:
    """For each of ``names``, the first file whose sections set it (where any does)."""
    found: dict[str, Path] = {}
    for path in files:
        try:
            sections = _sections(path)
        except ParameterError:
            continue  # said by check_params_files or by rcl itself
        for parameters in sections.values():
            for name in names:
                if name in parameters and name not in found:
                    found[name] = path
    return found
