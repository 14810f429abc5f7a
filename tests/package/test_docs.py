"""The documentation builds, warnings as errors, and covers the public names and verbs."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

import forcectrl
from forcectrl.cli.commands import build_parser as forcectrl_parser
from modelgen.cli import build_parser as modelgen_parser
from tests.helpers import REPO


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f",
                           str(REPO / "mkdocs.yml"), "-d", str(out)], capture_output=True,
                          text=True, cwd=REPO, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    warnings = [ln for ln in proc.stderr.splitlines() if ln.startswith("WARNING")]
    assert not warnings, warnings
    return out


def test_every_public_name_has_an_api_entry(site):
    html = (site / "api" / "index.html").read_text()
    missing = [n for n in forcectrl.__all__ if n != "__version__"
               and f'id="{forcectrl._LAZY[n]}.{n}"' not in html]
    assert not missing, missing


def test_every_verb_has_its_help_on_the_cli_page(site):
    html = (site / "cli" / "index.html").read_text()
    for tool, parser in (("forcectrl", forcectrl_parser()), ("modelgen", modelgen_parser())):
        sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        for verb in sub.choices:
            assert f"<code>{tool} {verb}</code>" in html, (tool, verb)
            assert f"usage: {tool} {verb}" in html, (tool, verb)


def test_the_readme_is_short_and_links_only_into_the_repository():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    for target in re.findall(r"\]\(([^)#]+)[^)]*\)", text):
        assert not target.startswith(("http:", "https:", "/")), target
        assert (REPO / target).exists(), target
