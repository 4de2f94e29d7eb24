"""The distribution installs the three code folders as neuroplan.* and nothing else."""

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
    assert ep.value == "neuroplan.clients.cli:main"


def test_kernels_import_starts_nothing():
    code = (
        "import neuroplan.kernels.occupancy, neuroplan.kernels.runtime as r; "
        "assert r.started() is None; print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().endswith("ok")
