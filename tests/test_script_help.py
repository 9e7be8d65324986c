"""Every script answers --help with its usage and exit 0 (a help string with a bare '%' made
argparse raise instead: run_graph.py, simulate.py and sweep.py crashed on --help)."""
from __future__ import annotations

from pathlib import Path

import pytest

from script_runner import load_script

SCRIPTS = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "scripts").glob("*.py")
                 if not p.stem.startswith("_") and p.stem != "dev")


@pytest.mark.parametrize("name", SCRIPTS)
def test_help_prints_usage_and_exits_0(name, capsys):
    module = load_script(name)
    with pytest.raises(SystemExit) as exc:
        module.main(["--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0, f"{name}.py --help exited {exc.value.code}"
    assert out.startswith("usage:") and "--help" in out, out[:300]
