"""The core install: every product module, the phantom and the CLI work without torch.

Each check runs in a fresh interpreter where the ``learn`` extra's packages cannot be
imported (a finder that refuses them), so it holds in the full environment too.
"""

from __future__ import annotations

import json
import pkgutil
import subprocess
import sys
import textwrap

import radioguide
from radioguide.cli.common import EXTRA_OF_MODULE

# Modules that are the learned methods (they need the ``learn`` extra).
LEARNED = ("radioguide.learn", "radioguide.depth", "radioguide.segmentation",
           "radioguide.sensing.jerry", "radioguide.sensing.learned", "radioguide.sensing.spot",
           "radioguide.sensing.evaluate", "radioguide.sensing.inference",
           "radioguide.phantom.stereo_data")
BLOCKED = sorted(m for m, extra in EXTRA_OF_MODULE.items() if extra == "learn")

_BLOCK = f"""
import importlib.abc, sys
class _NoLearnExtra(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {BLOCKED!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, _NoLearnExtra())
"""


def _without_learn(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", _BLOCK + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=300)


def core_modules() -> list[str]:
    """Every radioguide module that is not a learned method."""
    names = [m.name for m in pkgutil.walk_packages(radioguide.__path__, "radioguide.")]
    return sorted(n for n in names
                  if not any(n == p or n.startswith(f"{p}.") for p in LEARNED))


def test_the_core_lists_the_product_and_leaves_out_the_learned_methods():
    core = core_modules()
    for module in ("radioguide.tracking.stereo", "radioguide.runtime.session",
                   "radioguide.phantom.demo", "radioguide.sensing.jerry_folder",
                   "radioguide.cli.main", "radioguide.sim.render"):
        assert module in core
    assert not any(m.startswith(("radioguide.learn", "radioguide.depth")) for m in core)


def test_the_block_refuses_torch():
    res = _without_learn("import torch")
    assert res.returncode != 0 and "No module named 'torch'" in res.stderr


def test_every_core_module_imports_without_torch():
    res = _without_learn(f"""
        import importlib, json
        failed = {{}}
        for name in {core_modules()!r}:
            try:
                importlib.import_module(name)
            except Exception as exc:
                failed[name] = repr(exc)
        print(json.dumps(failed))
    """)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1]) == {}


def test_the_cli_helps_and_a_learned_command_says_what_to_install(tmp_path):
    config = tmp_path / "train.yaml"
    config.write_text("method: m3depth\ndata: {kind: phantom, frames: 2}\nmax_steps: 1\n")
    res = _without_learn(f"""
        import sys
        from typer.testing import CliRunner
        from radioguide.cli.main import app
        runner = CliRunner()
        for args in (["--help"], ["run", "--help"], ["depth", "train", "--help"]):
            r = runner.invoke(app, args)
            assert r.exit_code == 0 and "Usage" in r.stdout, (args, r.exit_code, r.stderr)
        r = runner.invoke(app, ["depth", "train", "--config", {str(config)!r},
                                "--out", {str(tmp_path / "run")!r}])
        sys.stdout.write(f"{{r.exit_code}}\\n{{r.stderr}}")
    """)
    assert res.returncode == 0, res.stderr
    code, *lines = res.stdout.strip().splitlines()
    assert code == "2" and len(lines) == 1, res.stdout
    assert "pip install 'radioguide[learn]'" in lines[0] and "torch" in lines[0]
    assert not (tmp_path / "run").exists()
