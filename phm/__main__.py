"""The ``phm`` command (``python -m phm``, and the console script): the command line of
``phm.cli``, with the two ways out that no command can catch itself.

- Ctrl-C while the command's module is still being imported (the first seconds of a cold
  start: scikit-learn, numba; ``phm.cli`` loads it only once it knows the command) ends with
  "phm: interrupted" and exit 130, not a traceback: even ``phm.cli`` itself is imported inside
  the handler for that reason.
- Output piped into a reader that stops early (``phm dataset info DIR | head``) ends the
  process quietly, as Unix tools do (SIGPIPE back to its default action), not with a
  BrokenPipeError traceback.
"""

from __future__ import annotations

import signal
import sys


def main(argv: list[str] | None = None) -> int:
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    try:
        from phm.cli import main as cli_main  # inside the Ctrl-C handler (module docstring)

        return cli_main(argv)
    except KeyboardInterrupt:  # during start-up; a running command reports its own (phm.cli.common.run)
        print("phm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
