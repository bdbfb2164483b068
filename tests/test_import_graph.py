"""The package import graph follows the layers of docs/architecture.md: every import (at
module level or inside a function) goes to the same group or to a lower layer, so there is
no cycle between groups and the service never imports the rig, the consumers or the SITL."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("smlc_rover", "sitl")

# Bottom to top: a group may import its own modules and any group of a lower layer, nothing
# else (groups of one layer do not import each other).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("foundation",),  # smlc_rover/__init__, settings, logs, exiting, ports, outputs
    ("core",),
    ("world",),
    ("mavlink", "telemetry"),
    ("service", "sitl"),
    ("sim", "consumers"),
    ("rig",),
    ("cli",),
)
SUBPACKAGES = {"core", "world", "mavlink", "telemetry", "service", "sim", "consumers", "rig", "cli"}
RANK = {group: rank for rank, layer in enumerate(LAYERS) for group in layer}


def group_of(module: str) -> str:
    """The layer group of a dotted module name of ours."""
    parts = module.split(".")
    if parts[0] == "sitl":
        return "sitl"
    if len(parts) > 1 and parts[1] in SUBPACKAGES:
        return parts[1]
    return "foundation"


def module_name(path: Path) -> str:
    """The dotted name of a source file under ROOT."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path) -> Iterator[tuple[int, str]]:
    """(line, dotted target) of every import of ours in a file, wherever it stands."""
    module = module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                targets = [".".join(base + ([node.module] if node.module else []))]
            else:
                targets = [node.module or ""]
        else:
            continue
        for target in targets:
            if target.split(".")[0] in PACKAGES:
                yield node.lineno, target


def group_edges(root: Path = ROOT) -> dict[tuple[str, str], list[str]]:
    """Imports between groups: (from, to) -> the places ("file:line -> target")."""
    edges: dict[tuple[str, str], list[str]] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            source = group_of(module_name(path))
            for line, target in imported(path):
                dest = group_of(target)
                if dest != source:
                    place = f"{path.relative_to(root)}:{line} -> {target}"
                    edges.setdefault((source, dest), []).append(place)
    return edges


def cycles(edges: dict[tuple[str, str], list[str]]) -> list[list[str]]:
    """The cycles of the group graph, each as the groups along it (depth-first search)."""
    graph: dict[str, set[str]] = {}
    for source, dest in edges:
        graph.setdefault(source, set()).add(dest)
    found: list[list[str]] = []
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> None:
        if node in path:
            found.append(path[path.index(node) :] + [node])
            return
        if node in done:
            return
        for dest in sorted(graph.get(node, ())):
            visit(dest, path + [node])
        done.add(node)

    for node in sorted(graph):
        visit(node, [])
    return found


def test_every_module_is_in_a_declared_group() -> None:
    groups = {group_of(module_name(path)) for package in PACKAGES for path in (ROOT / package).rglob("*.py")}
    assert groups <= set(RANK), groups - set(RANK)


def test_no_cycle_between_groups() -> None:
    assert cycles(group_edges()) == []


def test_imports_run_down_the_layers() -> None:
    wrong = [
        place
        for (source, dest), places in sorted(group_edges().items())
        if RANK[dest] >= RANK[source]
        for place in places
    ]
    assert wrong == [], "imports against the layer order (docs/architecture.md):\n" + "\n".join(wrong)


def test_a_cycle_is_found() -> None:
    edges: dict[tuple[str, str], list[str]] = {("rig", "service"): [], ("service", "rig"): []}
    assert cycles(edges) == [["rig", "service", "rig"]]
