"""mkdocs hook: the command-line reference (docs/cli.md) is the parsers' own help, put in
at build time, so the page never drifts from the options the tools take."""

from __future__ import annotations

import re

_MARK = re.compile(r"<!-- help: (forcectrl|modelgen) -->")


def _help(tool: str) -> str:
    if tool == "forcectrl":
        from forcectrl.cli.commands import build_parser
    else:
        from modelgen.cli import build_parser
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    parts = []
    for verb, p in sub.choices.items():
        parts.append(f"## `{tool} {verb}`\n\n```text\n{p.format_help().rstrip()}\n```\n")
    return "\n".join(parts)


def on_page_markdown(markdown: str, page: object, config: object, files: object) -> str:
    return _MARK.sub(lambda m: _help(m.group(1)), markdown)
