"""Where the installed model files and shipped scenarios are (package data, so a plain
``pip install .`` carries them)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def _folder(package: str) -> Path:
    # Installed (wheel) and editable installs both place these on the file system; MuJoCo's
    # compiler needs real paths (scene.xml includes quadrotor.xml).
    return Path(str(resources.files(package)))


def model_dir() -> Path:
    """Folder of the quadrotor MJCF (quadrotor.xml, scene.xml)."""
    return _folder("quadadapt.models") / "quadrotor"


def scenario_dir() -> Path:
    """Folder of the shipped scenarios."""
    return _folder("quadadapt.scenarios")


def sweep_dir() -> Path:
    """Folder of the shipped sweep files."""
    return _folder("quadadapt.sweeps")


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenario name → file, sorted by name."""
    return {p.stem: p for p in sorted(scenario_dir().glob("*.yaml"))}


def find_scenario(name_or_path: str) -> Path:
    """A scenario file given as a path, or a shipped scenario given by name (``identify``).
    A path that exists wins over a shipped name; anything else is returned as the path it
    names, so the loader reports it."""
    path = Path(name_or_path)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return path
    return shipped_scenarios().get(name_or_path, path)


def describe_shipped() -> list[tuple[str, str]]:
    """(name, first sentence of its description) for every shipped scenario."""
    import yaml  # only here: listing reads the files

    out = []
    for name, path in shipped_scenarios().items():
        try:
            text = str((yaml.safe_load(path.read_text()) or {}).get("description", "")).strip()
        except yaml.YAMLError:
            text = ""
        first = " ".join(text.split()).split(". ")[0].rstrip(".")
        out.append((name, first))
    return out
