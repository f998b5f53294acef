"""The documents a newcomer reads stay complete: docs/design.md names every module of the
engine, the service and the client in its folder (and none that is gone), and the README's
settings table lists every ``OVERTURE_`` setting."""

from __future__ import annotations

import re
from pathlib import Path

from service.settings import Settings

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("engine", "service", "overture_client")


def layout_paths() -> set[str]:
    """The paths the layout block of docs/design.md names (folders end with ``/``)."""
    text = (REPO / "docs" / "design.md").read_text()
    block = text.split("## Layout", 1)[1].split("```", 2)[1]
    paths: set[str] = set()
    folders: list[str] = []
    for line in block.splitlines():
        indent = len(line) - len(line.lstrip(" "))
        if not line.strip() or indent > 8:  # a description's second line
            continue
        depth = indent // 2
        name = line.split()[0]
        folders = folders[:depth]
        path = "".join(folders) + name
        paths.add(path)
        if name.endswith("/"):
            folders.append(name)
    return paths


def test_design_layout_names_every_module_in_its_folder() -> None:
    modules = {
        str(path.relative_to(REPO))
        for package in PACKAGES
        for path in (REPO / package).rglob("*.py")
        if "migrations" not in path.parts
    }
    listed = layout_paths()
    assert sorted(modules - listed) == [], "modules missing from docs/design.md's layout"
    stale = {p for p in listed if p.endswith(".py") and p.split("/")[0] in PACKAGES}
    assert sorted(stale - modules) == [], "docs/design.md's layout names modules that are gone"


def test_readme_settings_table_lists_every_setting() -> None:
    text = (REPO / "README.md").read_text()
    section = text.split("## Settings", 1)[1].split("\n## ", 1)[0]
    documented = set(re.findall(r"^\| `(OVERTURE_[A-Z0-9_]+)` \|", section, re.MULTILINE))
    settings = {f"OVERTURE_{name.upper()}" for name in Settings.model_fields}
    assert sorted(settings - documented) == [], "settings missing from the README's table"
    assert sorted(documented - settings) == [], "the README's table names unknown settings"
