"""Where a mechanism description is: a directory a tool is given, or one shipped with the package.

One rule for every tool that takes a ``mechanism`` (a scenario's key, the plant's parameter):
the value is a directory relative to a base (the scenario file's directory, the node's
working directory; an absolute path stands for itself), else the name of a directory under
:func:`shipped_mechanisms` (``config/mechanisms/2rpr``, ...).  :func:`robot_description` is
the URDF text exactly as its file holds it, what ``/robot_description`` carries.
"""

from __future__ import annotations

from pathlib import Path

from rpr_mechanism.errors import DescriptionError

__all__ = [
    "MECHANISMS_DIR_NAME",
    "URDF_FILE_NAME",
    "mechanism_directory",
    "robot_description",
    "shipped_mechanisms",
]

MECHANISMS_DIR_NAME = "mechanisms"
"""The directory under the package's ``config/`` holding the shipped descriptions."""

URDF_FILE_NAME = "robot.urdf"
"""The URDF file of a description directory."""

_PACKAGE = "rpr_singularity_control"
_CONFIG_DIR_NAME = "config"


def shipped_mechanisms() -> Path:
    """The directory of the shipped descriptions, ``config/mechanisms``.

    The source tree's (editable install) or, on a colcon install, the one under
    ``share/rpr_singularity_control``.
    """
    here = Path(__file__).resolve().parents[1] / _CONFIG_DIR_NAME
    if here.is_dir():
        return here / MECHANISMS_DIR_NAME
    from ament_index_python.packages import get_package_share_directory

    share = Path(get_package_share_directory(_PACKAGE))
    return share / _CONFIG_DIR_NAME / MECHANISMS_DIR_NAME


def mechanism_directory(value: object, base: str | Path, base_name: str) -> Path:
    """The description directory ``value`` names, resolved (see the module docstring).

    ``base``: the directory a relative ``value`` is taken from, called ``base_name`` in the
    error ("the scenario file", "the working directory").

    Raises
    ------
    DescriptionError
        ``value`` is not a non-empty string, or names neither a directory under ``base``
        nor one under :func:`shipped_mechanisms`; one sentence naming it and the known ones.
    """
    shipped = shipped_mechanisms()
    if not isinstance(value, str) or not value:
        raise DescriptionError(
            f"mechanism={value!r} must be a directory (relative to {base_name}) "
            f"or the name of one under {shipped}"
        )
    candidates = (Path(base) / value, shipped / value)
    directory = next((c for c in candidates if c.is_dir()), None)
    if directory is None:
        known = sorted(d.name for d in shipped.iterdir() if d.is_dir()) if shipped.is_dir() else []
        raise DescriptionError(
            f"mechanism={value!r} is neither a directory relative to {base_name} "
            f"({candidates[0]}) nor a mechanism under {shipped} (known: {', '.join(known)})"
        )
    return directory.resolve()


def robot_description(directory: str | Path) -> str:
    """The text of ``directory``'s robot.urdf, exactly as the file holds it (no newline changes).

    Raises
    ------
    DescriptionError
        The file is missing, unreadable or not UTF-8; one sentence naming it.
    """
    path = Path(directory) / URDF_FILE_NAME
    try:
        return path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise DescriptionError(f"{path}: cannot be read as UTF-8 text ({error})") from None
