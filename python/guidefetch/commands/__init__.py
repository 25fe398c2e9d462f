"""Subcommands of the ``guidefetch`` CLI, one module each (see ``guidefetch.cli``)."""
