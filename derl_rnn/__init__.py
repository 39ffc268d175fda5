"""derl_rnn: a minimal DERL-style RL framework for recurrent and continuous-time policies."""
import os

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")  # keep TensorFlow's C++ start-up chatter off the console
