"""The project's scripts run in the test's own process: ``scripts/<name>.py`` loaded as a
module and its ``main(argv)`` called, so a test sees its exit code and its stderr."""
from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]


def load_script(name: str) -> ModuleType:
    """scripts/<name>.py as a fresh module (its ``main(argv)`` returns the exit code)."""
    spec = importlib.util.spec_from_file_location(f"_script_{name}", ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_script(name: str, argv: list[str], capsys) -> tuple[int, str]:
    """(exit code, stderr) of scripts/<name>.py main(argv), run in this process."""
    try:
        code = load_script(name).main(argv)
    except SystemExit as exc:          # argparse: exit 2 with its usage message
        code = exc.code
    return code, capsys.readouterr().err
