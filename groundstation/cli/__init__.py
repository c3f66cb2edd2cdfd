"""``groundstation`` command line: ``main`` is the entry point of the ``groundstation`` script.

``commands`` registers the subcommands, ``values`` holds the argument value types, the
``*_options`` modules add each command's options, ``parser`` parses and dispatches.
"""

from groundstation.cli.parser import build_parser, main

__all__ = ["build_parser", "main"]
