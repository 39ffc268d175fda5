"""Command line: ``python -m derl_rnn.tune --space SPACE.json [flags] -- [derl_rnn.run flags]``,
the hyperparameter search of ``derl_rnn.studies.search``."""

import sys

from derl_rnn.studies.search import main

if __name__ == "__main__":
    sys.exit(main())
