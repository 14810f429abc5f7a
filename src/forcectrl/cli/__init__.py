"""The command line: ``forcectrl`` (:mod:`~forcectrl.cli.commands`, every verb) and its
identification verbs (:mod:`~forcectrl.cli.identify`: ``identify``, ``excite``).

Imports: anything of forcectrl; nothing imports it but ``modelgen``'s own command line.
"""

from forcectrl.cli.commands import main, one_line, quiet_broken_pipe, write_result

__all__ = ["main", "one_line", "quiet_broken_pipe", "write_result"]
