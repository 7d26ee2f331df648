"""Scripts that run in the peers venv (.venv-peers: TensorFlow Datasets, LeRobot), called by the interop tests."""
