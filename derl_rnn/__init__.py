"""derl_rnn: a minimal DERL-style RL framework for recurrent and continuous-time policies."""
