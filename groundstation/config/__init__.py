"""Reading the TOML configuration: vehicle presets (``load``) and controller gains (``gains``).

The shipped files themselves are data in the repository's top-level ``config/``
(installed as ``groundstation/config/data``); this package is the code that reads them.
"""
