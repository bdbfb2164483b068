"""The configuration files shipped with the package (the source tree's config/, as package
data), and writing them out as the start of a new deployment (`smlc-rover config write`)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PACKAGE_DIR = "shipped_config"


def shipped_files() -> dict[str, bytes]:
    """Every shipped file by name: rover.toml, sitl.toml, the Zenoh configs, the systemd
    unit, the ArduPilot parameter file and its service config."""
    folder = resources.files("smlc_rover").joinpath(PACKAGE_DIR)
    return {
        entry.name: entry.read_bytes()
        for entry in sorted(folder.iterdir(), key=lambda e: e.name)
        if entry.is_file()
    }


def write_configs(directory: Path, force: bool = False) -> list[Path]:
    """Write the shipped files into `directory` (made if missing); the paths written.

    Raises FileExistsError, writing nothing, if any of them exists and `force` is false."""
    files = shipped_files()
    existing = [directory / name for name in files if (directory / name).exists()]
    if existing and not force:
        raise FileExistsError(
            ", ".join(str(path) for path in existing) + " already exist" + ("s" if len(existing) == 1 else "")
        )
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, content in files.items():
        (directory / name).write_bytes(content)
        written.append(directory / name)
    return written
