"""The bottom layer: what any module may use and that knows nothing of RL. Cores and threads
(``cpu``), TensorFlow imported without its start-up lines (``quiet``), atomic file writes
(``files``), XLA's persistent cache (``compile_cache``) and the stop signals (``stop_signals``)."""
