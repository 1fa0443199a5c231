"""``python -m seattune.cli``: the ``seattune`` command."""

from seattune.cli import main

main()
