"""Where the shipped configuration lives (``config/``), found at call time, never at import.

Search order: a folder the caller names; the source checkout (``<repo>/config``, also what an
editable install sees); ``share/fps_coords/config`` of an installed copy (pip installs it under
``sys.prefix``; colcon under the package's install prefix).
"""

import os
import sys
from pathlib import Path

from .errors import ConfigurationError

PACKAGE = "fps_coords"


def _candidates():
    here = Path(__file__).resolve().parent
    yield here.parent / "config"
    yield Path(sys.prefix) / "share" / PACKAGE / "config"
    # colcon: <prefix>/lib/pythonX.Y/site-packages/fps_coords -> <prefix>/share/fps_coords/config
    for parent in here.parents:
        yield parent / "share" / PACKAGE / "config"


def config_dir(path=None):
    """The configuration folder: ``path`` if given (must exist), else the shipped one.

    Raises ConfigurationError naming every place searched when nothing is found.
    """
    if path is not None:
        p = Path(path)
        if not p.is_dir():
            raise ConfigurationError(f"configuration folder {os.fspath(p)!r} does not exist")
        return p
    tried = []
    for cand in _candidates():
        tried.append(os.fspath(cand))
        if (cand / "sites.yaml").is_file():
            return cand
    raise ConfigurationError("no fps_coords configuration folder found; searched: " + ", ".join(tried))


def load_yaml_mapping(path, what, error=ConfigurationError):
    """The YAML mapping in ``path``; ``error`` (an FPSError class) naming ``what`` and the path when
    the file cannot be read, is not valid YAML, or is not a mapping."""
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise error(f"{what} {os.fspath(path)!r}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise error(f"{what} {os.fspath(path)!r} is not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise error(f"{what} {os.fspath(path)!r} must be a mapping, got {type(doc).__name__}")
    return doc
