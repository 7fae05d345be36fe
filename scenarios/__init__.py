"""Built-in scenarios (YAML), read through :func:`importlib.resources.files`."""
