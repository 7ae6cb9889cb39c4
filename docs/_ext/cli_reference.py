"""The ``workbench-cli`` directive: the command line's reference, generated from its argument parser.

Each command's section is exactly what ``workbench COMMAND --help`` prints (at a width of
:data:`workbench.cli.HELP_WIDTH` columns), so the page cannot drift from the program.
"""

from __future__ import annotations

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

from workbench.cli import command_help


class WorkbenchCli(SphinxDirective):
    """Emit one section per command, titled by the command, holding its ``--help`` text."""

    def run(self):
        sections = []
        for command, text in command_help().items():
            section = nodes.section(ids=[nodes.make_id(command)], names=[nodes.fully_normalize_name(command)])
            section += nodes.title(text=command)
            section += nodes.literal_block(text, text, language="text")
            self.state.document.note_implicit_target(section, section)
            sections.append(section)
        return sections


def setup(app):
    app.add_directive("workbench-cli", WorkbenchCli)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
