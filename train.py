"""Score, compare and tune chatter controllers of lathe_env: the documented entry point of the command line
(``python train.py COMMAND --help``; the commands live in :mod:`lathe_env.cli`, also installed as ``lathe-env``)."""

from lathe_env.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
