"""Running studies: the launcher every experiment trains through (``launcher``) and what the
scripts in experiments/ share, their command line, settings, sizes and tables (``experiment``)."""

from derl_rnn.quiet import import_tensorflow

import_tensorflow()  # the experiment scripts load TensorFlow through these modules: without its C++ noise
