"""Built-in relaysim strategies. They are plugins like any other: the framework finds them only
through the ``relaysim.strategies`` entry-point group declared in ``pyproject.toml``."""
