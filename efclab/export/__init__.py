"""What a user takes away: the controller config (TOML), the same controller in Python, and its C code.

:mod:`efclab.export.config` reads and writes the config and runs the controller it describes;
:mod:`efclab.export.c_code` generates the C sources of its 1 ms step.
"""
