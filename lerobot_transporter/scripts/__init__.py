"""Command-line entry points of lerobot-transporter."""

from __future__ import annotations

import argparse
import warnings


class DeprecatedAlias(argparse.Action):
    """An old flag that keeps working: stores into the new flag's ``dest`` and warns
    (``FutureWarning``, shown by default). ``new_flag`` names the flag to use instead::

        ap.add_argument("--split", choices=SPLITS, default="train")
        ap.add_argument("--mode", dest="split", choices=SPLITS, action=DeprecatedAlias,
                        new_flag="--split", help=argparse.SUPPRESS)
    """

    def __init__(self, option_strings, dest, new_flag: str, **kwargs):
        self.new_flag = new_flag
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        warnings.warn(f"{parser.prog}: {option_string} is deprecated, use {self.new_flag}", FutureWarning,
                      stacklevel=2)
        setattr(namespace, self.dest, values)
