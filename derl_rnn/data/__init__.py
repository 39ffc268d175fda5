"""The data between the stages, without TensorFlow: observations and actions of any gymnasium
space (``spaces``), the returns and the cutting of a rollout into windows (``trajectory``), and the
typed ``Rollout`` and ``SequenceBatch`` that pass from the runner to an algorithm (``batches``)."""
