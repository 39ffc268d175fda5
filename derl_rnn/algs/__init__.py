"""Policy-gradient algorithms, each a subclass of ``algorithm.Algorithm`` with its own defaults
in ``derl_rnn.config``: ``ppo`` (PPO-Clip over masked sequences) and ``reinforce`` (masked
REINFORCE, as in the blog post)."""
