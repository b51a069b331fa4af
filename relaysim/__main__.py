"""``python -m relaysim``: the same CLI as the ``relaysim`` command."""

from relaysim.cli import main

main()
