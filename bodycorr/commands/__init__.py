"""Subcommands of the ``bodycorr`` command line, one module each (see ``bodycorr.cli``)."""
