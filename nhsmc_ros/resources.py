"""Installed data files (config/, launch/) of the package, found the way ros2 would."""

from __future__ import annotations

from pathlib import Path

from .wire.msgdefs import DefinitionNotFound, share_dir


def package_file(relative: str) -> Path:
    """`share/nhsmc_ros/<relative>` when installed, else the source tree's copy."""
    try:
        candidate = share_dir("nhsmc_ros") / relative
        if candidate.exists():
            return candidate
    except DefinitionNotFound:
        pass
    candidate = Path(__file__).resolve().parent.parent / relative
    if candidate.exists():
        return candidate
    raise FileNotFoundError(f"nhsmc_ros data file {relative} not found")
