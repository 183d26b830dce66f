"""The one exception type for user mistakes; importable without torch (``train.py --help`` and config errors stay fast).

:class:`BlendError` is re-exported by :mod:`blend_rl.run`, so ``from blend_rl.run import BlendError`` keeps working.
"""


class BlendError(Exception):
    """A problem with the user's input (config, files) that has a clear fix; printed without a traceback."""
