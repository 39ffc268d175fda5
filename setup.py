from setuptools import find_packages, setup

setup(
    name="derl_rnn",
    version="0.1.0",
    description="Minimal DERL-style RL framework for recurrent and continuous-time policies (TF2, Keras 3)",
    packages=find_packages(include=["derl_rnn", "derl_rnn.*"]),
    python_requires=">=3.10",
    install_requires=[
        "tensorflow>=2.16,<3",
        "tensorflow-probability>=0.24",
        "tf-keras>=2.16",
        "keras>=3.3,<4",
        "gymnasium[mujoco]>=1.1,<2",
        "mujoco>=3.1",
        "numpy>=1.26",
        "matplotlib>=3.7",
        "tensorboard>=2.16",
    ],
    extras_require={
        "test": ["pytest>=7", "pytest-xdist>=3"],  # xdist: the suite on every core (tests/conftest.py)
        # the linter and formatter .ci/run checks with (pinned: formatting must not change under us)
        "dev": ["ruff==0.17.7"],
        # reference implementations the tests compare against when present (ncps: the CfC cell)
        "compare": ["ncps>=1.0"],
        # python -m derl_rnn.export --onnx, and the test that runs its model.onnx (1.17: numpy 2, protobuf >= 3.20)
        "onnx": ["tf2onnx>=1.17", "onnxruntime>=1.17"],
        # --backend ray on the experiment scripts and derl_rnn.tune: one Ray Tune trial per run (tested with 2.61)
        "ray": ["ray[tune]>=2.50"],
        # python -m derl_rnn.tune: Optuna's TPE, pruning and journal storage (4.0: JournalFileBackend)
        "tune": ["optuna>=4.0"],
        # IQM and stratified-bootstrap intervals in the experiment tables; rliable pins arch < 8, and
        # arch 7 fails to import under pandas 3
        "stats": ["rliable>=1.2", "pandas<3"],
        # --vec-env envpool: EnvPool's C++ vector envs (1.2: InvertedPendulum-v5, gymnasium's step API)
        "envpool": ["envpool>=1.2"],
        # experiments/minigrid_memory.py: MiniGrid's memory task (Dict observations, 7x7 image view)
        "minigrid": ["minigrid>=3.0"],
        # experiments/popgym_memory.py: POPGym's memory tasks (Morad et al. 2023), ids popgym-NAME-v0
        "popgym": ["popgym>=1.0"],
    },
)
