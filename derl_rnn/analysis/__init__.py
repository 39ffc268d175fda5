"""Looking inside trained policies (the studies that train them are in ``derl_rnn.studies``).

Every function works on any saved run folder (``derl_rnn.analysis.frozen_policy.load_policy``)
and every plot is drawn on a bare ``matplotlib.figure.Figure`` (Agg, no display):

- ``agent``: a saved policy acting in single envs exactly as in training (normalised
  observations, carried inner state, clipped actions), and batched probes of it;
- ``failures``: the report's failure-rate protocol; ``render``: frames of an episode;
- ``portraits``, ``responses``, ``activations``, ``cell_drawing``: report figs. 8-12;
- ``curves``: learning curves over seeds from progress.csv or TensorBoard events;
  ``stats``: aggregates over seeds with their confidence intervals.

``agent`` loads TensorFlow (quietly: ``derl_rnn.system.quiet``); ``curves``, ``stats`` and ``figures``
need none.
"""
