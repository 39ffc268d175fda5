"""What a run folder holds and how it is read and written: its layout, config and lock
(``run_folder``), the checkpoints (``checkpoint``) and the curves (``logger``: progress.csv and
TensorBoard's events)."""
