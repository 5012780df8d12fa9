"""The built-in stochshape plugins.

Each module registers its components through an entry point of group ``"stochshape"``
(see ``pyproject.toml``), exactly as a third-party package would; the core package never
imports this one.
"""
