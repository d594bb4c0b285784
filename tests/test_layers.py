"""The house's rules, from the source: who may import whom (docs/architecture.md).

The layers are read from the table in docs/architecture.md ("| layer | packages |"), so the
documentation and this test cannot drift apart. Every ``import`` in ``gesturebot/`` —
at module level or inside a function — is resolved to the package it reaches; an import
of a package in a higher layer, or of another package of the same layer, fails, and so
does any cycle between packages. No module imports a private name (``_x``) from another
module.
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "gesturebot"


def _layers() -> dict[str, int]:
    """Package -> layer number (0 at the bottom), from docs/architecture.md."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    table = text[text.index("| layer | packages |") :].split("\n\n")[0].splitlines()[2:]
    out: dict[str, int] = {}
    for row in table:
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        layer = int(cells[0])
        for name in re.findall(r"`(gesturebot[\w.]*)`", cells[1]):
            out[name] = layer
    assert out, "no layer table in docs/architecture.md"
    return out


def _module(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def _imports():
    """(module, imported module, name or None, line) for every gesturebot import."""
    for path in sorted(SRC.rglob("*.py")):
        mod, is_pkg = _module(path)
        here = mod.split(".") if is_pkg else mod.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[: len(here) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] != "gesturebot":
                    continue
                for alias in node.names:
                    yield mod, target, alias.name, node.lineno
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "gesturebot":
                        yield mod, alias.name, None, node.lineno


def _package(module: str, layers: dict[str, int]) -> str:
    """The longest package of the layer table that ``module`` belongs to."""
    best = max((p for p in layers if module == p or module.startswith(p + ".")), key=len,
               default=None)  # fmt: skip
    assert best is not None, f"{module} is in no layer of docs/architecture.md"
    return best


def test_every_module_belongs_to_a_layer_of_the_documented_house():
    layers = _layers()
    for path in SRC.rglob("*.py"):
        _package(_module(path)[0], layers)


def _violations(imports, layers: dict[str, int]) -> list[str]:
    bad = []
    for mod, target, name, line in imports:
        src = _package(mod, layers)
        full = f"{target}.{name}" if name else target
        dst = _package(target, layers)
        if src != dst and layers[dst] >= layers[src]:
            bad.append(f"{mod}:{line} imports {full} ({dst}, layer {layers[dst]}) from layer "
                       f"{layers[src]}")  # fmt: skip
    return bad


def test_no_import_goes_up_or_sideways_across_the_layers():
    bad = _violations(_imports(), _layers())
    assert not bad, "\n".join(bad)


def test_there_is_no_cycle_between_packages():
    layers = _layers()
    graph: dict[str, set[str]] = defaultdict(set)
    for mod, target, _, _ in _imports():
        a, b = _package(mod, layers), _package(target, layers)
        if a != b:
            graph[a].add(b)

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for nxt in graph[todo.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    cycles = [p for p in list(graph) if p in reach(p)]
    assert not cycles, f"packages on an import cycle: {cycles}"


def test_no_module_imports_a_private_name_from_another_module():
    bad = [f"{mod}:{line} imports {name} from {target}"
           for mod, target, name, line in _imports()
           if name is not None and name.startswith("_") and not name.startswith("__")]  # fmt: skip
    assert not bad, "\n".join(bad)


def test_the_checker_catches_upward_and_sideways_imports():
    """The checker itself, on made-up imports: down is fine, up and sideways are not."""
    layers = _layers()
    fine = [("gesturebot.experiments.study", "gesturebot.interaction.loop", "X", 1)]
    up = [("gesturebot.recognition.engine", "gesturebot.experiments.study", "run_study", 2)]
    sideways = [("gesturebot.sim.world", "gesturebot.hardware.replay", "replay_bag", 3)]
    assert _violations(fine, layers) == []
    assert len(_violations(up, layers)) == 1 and len(_violations(sideways, layers)) == 1
