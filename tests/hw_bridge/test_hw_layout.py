"""The hardware bridge's layout: it uses only jaxsoft's public API, keeps its public names, and its
``rig`` subcommand module has the interface the jaxsoft dispatcher expects."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import hw_bridge

PACKAGE = Path(hw_bridge.__file__).parent
SOURCES = sorted(PACKAGE.rglob("*.py"))

# every name tests, jaxsoft and the benchmarks imported from hw_bridge.virtual before it became a package
VIRTUAL_NAMES = ("TRACKER_FAULTS", "VALVE_FAULTS", "FaultInjector", "VirtualPort", "VirtualRobot", "SimulatedPolaris",
                 "SimulatedValveBoard", "VirtualRig", "serve_pty", "default_tracker_transform", "make_rom",
                 "LinearTestPlant", "jitted_step", "DeviceUnplugged")


def _trees():
    return [(path, ast.parse(path.read_text(encoding="utf-8"))) for path in SOURCES]


def test_sources_found():
    assert len(SOURCES) >= 20 and PACKAGE / "virtual" / "__init__.py" in SOURCES


def test_only_jaxsofts_public_api_is_imported():
    offending = []
    for path, tree in _trees():
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("jaxsoft")]
                offending += [f"{path.name}:{node.lineno} import {n}" for n in names if n != "jaxsoft"]
            elif (isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("jaxsoft")
                  and (node.module != "jaxsoft" or any(a.name.startswith("_") for a in node.names))):
                offending.append(f"{path.name}:{node.lineno} from {node.module} import ...")
    assert offending == []


def test_no_import_guarded_by_import_error():
    guarded = []
    for path, tree in _trees():
        for node in ast.walk(tree):
            if isinstance(node, ast.ExceptHandler) and node.type is not None:
                names = {n.id for n in ast.walk(node.type) if isinstance(n, ast.Name)}
                if names & {"ImportError", "ModuleNotFoundError"}:
                    guarded.append(f"{path.name}:{node.lineno}")
    assert guarded == []


def test_modules_and_functions_stay_small():
    long_files = [p.name for p in SOURCES if len(p.read_text(encoding="utf-8").splitlines()) > 500]
    long_functions = []
    for path, tree in _trees():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                size = node.end_lineno - node.lineno + 1
                doc = ast.get_docstring(node) or ""
                if size > 80 and "Long because" not in doc:
                    long_functions.append(f"{path.name}:{node.name} ({size} lines)")
    assert long_files == [] and long_functions == []


@pytest.mark.parametrize("name", VIRTUAL_NAMES)
def test_virtual_names_still_importable(name):
    from hw_bridge import virtual

    assert hasattr(virtual, name)
    assert name.endswith("FAULTS") or getattr(virtual, name).__module__.startswith("hw_bridge.virtual._")


def test_rig_subcommand_module_interface():
    cli = importlib.import_module("hw_bridge.cli")
    assert cli.HELP == "run the controller on the real rig or the virtual rig"
    assert cli.__doc__.startswith("``jaxsoft rig``")
    assert callable(cli.add_arguments) and callable(cli.run)
    from jaxsoft.cli import plugin_subcommands

    assert plugin_subcommands()["rig"] == ("hw_bridge.cli", cli.HELP)  # found through the entry point


def test_the_core_never_names_hw_bridge():
    import pathlib

    import jaxsoft

    root = pathlib.Path(jaxsoft.__file__).parent
    hits = [str(p) for p in root.rglob("*.py") if "hw_bridge" in p.read_text()]
    assert hits == []
