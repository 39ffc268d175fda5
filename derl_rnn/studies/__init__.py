"""Running studies, without TensorFlow in this process (each run trains in a process of its own):

- ``runs``: one run brought to its total, skipped when finished, resumed when interrupted;
- ``launcher``: a study's runs in parallel, on a local pool or on Ray (``ray_backend``);
- ``experiment``: what the scripts in experiments/ share: their command line, settings, tables;
- ``search``: the hyperparameter search with Optuna (``python -m derl_rnn.tune``).
"""
