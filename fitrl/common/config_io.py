"""Config files in, one-line errors out: the YAML loader every ``--config`` path goes through.

:func:`load_yaml` reads a config file with OmegaConf's safe loader (which caps how far YAML anchors
may expand); a file that is not UTF-8, not YAML, expands past that cap or is not a mapping is one
:class:`ConfigFileError` (a ``ValueError``) naming the file and, where the parser knows it, the
line. (The schema checks of the values are :func:`fitrl.common.validate.apply_checked`.)

Examples:
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "bad.yaml"
    >>> _ = f.write_text("a: 1\\nb: [1, 2\\nc: 3\\n")
    >>> try:
    ...     load_yaml(f)
    ... except ConfigFileError as e:
    ...     print(str(e).replace(str(f), "F"))
    config file F: did not find expected ',' or ']' while parsing a flow sequence started on line 2 (line 3)
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

__all__ = ["ConfigFileError", "load_yaml"]


class ConfigFileError(ValueError):
    """A config file that cannot be read as a YAML mapping, or a value its schema refuses (one line)."""


def _yaml_problem(e: yaml.YAMLError) -> str:
    """One line from a PyYAML error: its problem (first sentence), its context and the line number."""
    if not isinstance(e, yaml.MarkedYAMLError):
        return " ".join(str(e).split())
    problem = " ".join((e.problem or "").split())
    if "expansion exceeds" in problem:  # OmegaConf's alias-expansion cap
        problem = problem.split(". ")[0] + ": its anchors / aliases expand to too many nodes"
    ctx = " ".join((e.context or "").split())
    if ctx:
        where = f" started on line {e.context_mark.line + 1}" if e.context_mark is not None else ""
        problem = f"{problem} {ctx}{where}" if problem else ctx
    mark = e.problem_mark or e.context_mark
    return f"{problem} (line {mark.line + 1})" if mark is not None else problem


def load_yaml(path: str | os.PathLike, error: type[Exception] = ConfigFileError) -> DictConfig:
    """The mapping in YAML file ``path`` (OmegaConf's safe loader and alias-expansion cap).

    Raises ``error`` (one line: ``config file <path>: <problem> (line N)``) for a file that is not
    UTF-8 text, not YAML, expands past OmegaConf's node cap, or holds something other than a mapping;
    a missing file is ``FileNotFoundError``.
    """
    path = Path(path)
    try:
        cfg = OmegaConf.load(path)
    except FileNotFoundError:
        raise
    except UnicodeDecodeError as e:
        raise error(f"config file {path}: not UTF-8 text (byte {e.start}); is it a YAML file?") from None
    except yaml.YAMLError as e:
        raise error(f"config file {path}: {_yaml_problem(e)}") from None
    except (OmegaConfBaseException, ValueError) as e:  # e.g. a top-level scalar
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise error(f"config file {path}: {first}") from None
    if not isinstance(cfg, DictConfig):
        kind = "list" if isinstance(cfg, ListConfig) else type(cfg).__name__
        raise error(f"config file {path}: expected a mapping of key: value lines, got a YAML {kind}")
    return cfg
