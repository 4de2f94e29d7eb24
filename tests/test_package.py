"""The distribution installs the three code folders as neuroplan.* and nothing else."""

import ast
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("kernels", "service", "clients")


def test_wheel_contains_every_module_under_neuroplan(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
    )
    wheel = next(tmp_path.glob("neuroplan-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {
        f"neuroplan/{p.relative_to(ROOT).as_posix()}"
        for folder in FOLDERS
        for p in (ROOT / folder).rglob("*.py")
    }
    assert expected, "no source modules found"
    assert expected <= names, sorted(expected - names)
    assert "neuroplan/service/robot/models/puma560.urdf" in names
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"neuroplan"}, tops


def test_console_script_entry_point():
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "neuroplan"]
    assert ep.value == "neuroplan.service.cli:main"


def test_kernels_import_starts_nothing():
    code = (
        "import neuroplan.kernels.occupancy, neuroplan.kernels.runtime as r; "
        "assert r.started() is None; print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().endswith("ok")


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def _loaded_after(statement: str) -> set[str]:
    return {m.split(".")[0] for m in _modules_after(statement)}


def test_import_boundaries():
    """The protocol loads no transport, solver or viewer; the planner library loads no Zenoh
    and no viewer; the public fronts are importable."""
    heavy = {"zenoh", "taichi", "pybullet", "rerun"}
    assert not heavy & _loaded_after("import neuroplan.clients.protocol")
    assert not heavy & _loaded_after("import neuroplan.clients")
    loaded = _loaded_after("from neuroplan.service import Planner, PlanResult, PlannerSettings")
    assert not {"zenoh", "pybullet", "rerun"} & loaded
    assert "zenoh" in _loaded_after("from neuroplan.clients import PlannerClient")


def test_the_planning_library_and_the_clients_do_not_import_each_other():
    """The planner knows no wire; the clients (and their command line) know no service."""
    planner = _modules_after("import neuroplan.service.planning.planner")
    assert not {m for m in planner if m.startswith("neuroplan.clients")}
    clients = _modules_after(
        "import neuroplan.clients.cli, neuroplan.clients.commands, neuroplan.clients.client"
    )
    assert not {m for m in clients if m.startswith("neuroplan.service")}


def _definitions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def test_functions_are_short():
    """At most 80 lines a function, 120 a Taichi kernel (loops a kernel unrolls read better
    in one piece)."""
    long = []
    for folder in (*FOLDERS, "benchmarks"):
        for path in (ROOT / folder).rglob("*.py"):
            for fn in _definitions(ast.parse(path.read_text())):
                kernel = any(ast.unparse(d).endswith("kernel") for d in fn.decorator_list)
                if fn.end_lineno - fn.lineno + 1 > (120 if kernel else 80):
                    long.append(f"{path.relative_to(ROOT)}:{fn.lineno} {fn.name}")
    assert not long, long


def test_modules_are_small_and_say_what_they_are_for():
    for folder in FOLDERS:
        for path in (ROOT / folder).rglob("*.py"):
            text = path.read_text()
            assert text.count("\n") <= 420, f"{path.relative_to(ROOT)} has {text.count(chr(10))}"
            if text.strip():
                assert text.lstrip().startswith('"""'), f"{path.relative_to(ROOT)}: no docstring"
