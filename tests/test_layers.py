"""The package layering of the README's "Layout": no package imports one above it, so there
are no import cycles between packages and each layer can be used (and imported) without
the ones above."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "smartgait"

LAYERS = (
    ("geometry", "timing", "offline"),
    ("messages", "joint_command"),
    ("robot",),
    ("scenario",),
    ("visualization",),
    ("swing",),
    ("cycle",),
    ("estimation", "gait"),
    ("adaptor",),
    ("hardware",),
    ("control",),
    ("station",),
    ("metrics",),
    ("runs",),
    ("testing",),
)
"""Bottom to top. A module may import its own package and packages of lower layers only
(two packages of one layer do not import each other)."""

LAYER_OF = {name: i for i, names in enumerate(LAYERS) for name in names}


def top_level(module: str) -> str | None:
    """``smartgait.gait.scheduler`` -> ``gait``; None outside smartgait."""
    parts = module.split(".")
    return parts[1] if parts[0] == "smartgait" and len(parts) > 1 else None


def smartgait_imports(path: Path):
    """(line, imported module) of every import in the file, at any depth (a function's
    lazy import counts as much as one at the top)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module


def test_every_package_is_in_a_layer():
    packages = {p.stem for p in PACKAGE.iterdir() if p.suffix == ".py" or p.is_dir()}
    packages -= {"__init__", "__pycache__"}
    assert packages == set(LAYER_OF), "update LAYERS and the README's Layout"


def test_no_package_imports_one_above_it():
    violations = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(ROOT).with_suffix("")
        own = top_level(".".join(relative.parts))
        if own is None:  # smartgait/__init__.py
            continue
        for line, module in smartgait_imports(path):
            other = top_level(module)
            if other is None or other == own:
                continue
            if LAYER_OF[other] >= LAYER_OF[own]:
                violations.append(f"{path.relative_to(ROOT)}:{line} ({own}) imports {module}")
    assert not violations, "\n".join(violations)


@pytest.mark.parametrize("layer", range(len(LAYERS)), ids=lambda i: "+".join(LAYERS[i]))
def test_each_layer_imports_alone_in_a_fresh_interpreter(layer):
    """``python -c "import smartgait.<every module of the layer>"``: it loads nothing of
    the layers above."""
    modules = []
    for name in LAYERS[layer]:
        target = PACKAGE / name
        paths = sorted(target.rglob("*.py")) if target.is_dir() else [target.with_suffix(".py")]
        for path in paths:
            parts = path.relative_to(ROOT).with_suffix("").parts
            modules.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in modules)
        + "print(' '.join(sorted({m.split('.')[1] for m in sys.modules"
        " if m.startswith('smartgait.')})))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    loaded = set(result.stdout.split())
    above = {name for name in loaded if LAYER_OF[name] > layer}
    assert not above, f"importing {LAYERS[layer]} loaded {sorted(above)}"
