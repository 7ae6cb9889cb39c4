"""The ``workbench-cli`` directive: the command line's reference, generated from its argument parser.

Each command's section is exactly what ``workbench COMMAND --help`` prints (at a width of
:data:`workbench.cli.HELP_WIDTH` columns), so the page cannot drift from the program.
"""

from __future__ import annotations

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

from workbench.cli import command_help


class WorkbenchCli(SphinxDirective):
    """Emit one section per command, titled by the command, holding its ``--help`` text."""

    def run(self):
        lines: list[str] = []
        for command, text in command_help().items():
            lines += [command, "-" * len(command), "", ".. code-block:: text", ""]
            lines += ["   " + line if line else "" for line in text.splitlines()]
            lines.append("")
        node = nodes.Element()
        nested_parse_with_titles(self.state, StringList(lines, source="workbench --help"), node)
        return node.children


def setup(app):
    app.add_directive("workbench-cli", WorkbenchCli)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
