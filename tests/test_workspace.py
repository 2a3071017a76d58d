"""The workspace itself: idempotent set-up, layout conventions, pure cores free of rclpy."""

from __future__ import annotations

import ast
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import TOP, requires_ros

PY_PACKAGES = ("micropos_common", "micropos_plant", "micropos_control", "micropos_pickup", "micropos_bag",
               "micropos_live", "micropos_bringup")
# Modules that are ROS glue by design; everything else in a package is its pure core.
GLUE = ("_node.py", "launch.py")
GLUE_PACKAGES = ("micropos_common",)
GLUE_DIRS = ("cli", "jobs")
GLUE_MODULES = ("runner.py",)


def _core_modules():
    for pkg in PY_PACKAGES:
        if pkg in GLUE_PACKAGES:
            continue
        for path in sorted((TOP / "src" / pkg / pkg).rglob("*.py")):
            rel = path.relative_to(TOP / "src" / pkg / pkg)
            if path.name.endswith(GLUE) or path.name in GLUE_MODULES or rel.parts[0] in GLUE_DIRS:
                continue
            yield path


@pytest.mark.parametrize("path", list(_core_modules()), ids=lambda p: str(p.relative_to(TOP / "src")))
def test_pure_core_modules_do_not_import_rclpy(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [f"{node.module}.{a.name}" if node.module == "micropos_common" else node.module
                     for a in node.names]
        for name in names:
            assert name.split(".")[0] != "rclpy", f"{path.name} imports {name}"
            assert not name.startswith("micropos_common") or name in PURE_COMMON, name


#: the modules of micropos_common a pure core may import: the graph's contracts, without rclpy
PURE_COMMON = ("micropos_common.topics", "micropos_common.batches")


@pytest.mark.parametrize("module", PURE_COMMON)
def test_the_contract_modules_of_micropos_common_are_pure(module: str):
    tree = ast.parse((TOP / "src" / "micropos_common" / f"{module.replace('.', '/')}.py").read_text())
    imports = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    allowed = ("__future__", "typing", "collections.abc")
    assert all(isinstance(n, ast.ImportFrom) and n.module in allowed for n in imports), module


@pytest.mark.parametrize("pkg", PY_PACKAGES)
def test_ament_python_conventions(pkg: str):
    root = TOP / "src" / pkg
    assert (root / "resource" / pkg).exists(), "resource marker"
    xml = ET.parse(root / "package.xml").getroot()
    assert xml.get("format") == "3"
    assert xml.findtext("name") == pkg
    assert xml.find("export/build_type").text == "ament_python"
    cfg = (root / "setup.cfg").read_text()
    assert f"script_dir=$base/lib/{pkg}" in cfg and f"install_scripts=$base/lib/{pkg}" in cfg
    declared = {e.text for e in xml.findall("exec_depend")}
    # every micropos package this package's modules import is a declared dependency
    imported = set()
    for path in (root / pkg).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module.split(".")[0])
            elif isinstance(node, ast.Import):
                imported.update(a.name.split(".")[0] for a in node.names)
    ours = {m for m in imported if m.startswith("micropos_") and m != pkg}
    assert ours <= declared, f"undeclared: {ours - declared}"


@requires_ros
def test_installed_executables_are_where_ros2_run_looks():
    for pkg, exe in (("micropos_plant", "plant_node"), ("micropos_control", "deadbeat_node"),
                     ("micropos_pickup", "pickup_estimator_node"), ("micropos_pickup", "centring_node"),
                     ("micropos_bag", "recorder_node"), ("micropos_live", "live_node")):
        path = TOP / "ros2_ws" / "install" / pkg / "lib" / pkg / exe
        assert path.exists(), path
        assert path.read_text().startswith(f"#!{TOP / '.venv' / 'bin' / 'python'}"), path


@requires_ros
def test_second_setup_is_quick_and_rebuilds_nothing():
    install = TOP / "ros2_ws" / "install"
    before = {p: p.stat().st_mtime_ns for p in install.rglob("*") if p.is_file() and not p.is_symlink()}
    t0 = time.monotonic()
    out = subprocess.run([str(TOP / "scripts" / "setup.sh")], capture_output=True, text=True, check=True)
    took = time.monotonic() - t0
    assert "building" not in out.stdout and "installing" not in out.stdout, out.stdout
    after = {p: p.stat().st_mtime_ns for p in install.rglob("*") if p.is_file() and not p.is_symlink()}
    assert before == after
    assert took < 30.0  # seconds, not the minutes a rebuild takes; the figure itself is in the closing note
