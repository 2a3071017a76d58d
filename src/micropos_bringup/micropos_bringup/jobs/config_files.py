"""Reading a job's YAML files (a run's plant and model, the separation's settings): a mapping, or a clear error."""

from __future__ import annotations

from pathlib import Path

import yaml


def read_mapping(path: Path, what: str) -> dict:
    """The mapping at the top of the YAML file ``path``; ValueError naming ``what`` and the file otherwise."""
    path = Path(path)
    try:
        tree = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"cannot read the {what} file {path}: {exc.strerror}") from exc
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ValueError(f"the {what} file {path} is not valid YAML: {exc}") from exc
    if not isinstance(tree, dict):
        raise ValueError(f"the {what} file {path} must hold a mapping at the top")
    return tree
