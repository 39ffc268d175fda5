"""The parts of a policy around its recurrent core: the observation encoder (``obs_encoder``, with
``image_cnn`` for image parts) and the action distribution of each space (``distributions``)."""
