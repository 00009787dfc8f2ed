"""The command's dispatcher: a subcommand whose package fails to import is unavailable, not fatal."""

import sys

from jaxsoft.cli import _available


def test_a_package_that_fails_to_import_only_loses_its_subcommand(tmp_path, monkeypatch):
    pkg = tmp_path / "brokenplugin"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from os import no_such_name\n")  # ImportError, not ModuleNotFoundError
    (pkg / "cli.py").write_text("HELP = 'never read'\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert _available("brokenplugin.cli") is False
    assert _available("no_such_package_anywhere.cli") is False
    assert _available("jaxsoft.cli.sweep") is True
    sys.modules.pop("brokenplugin", None)
