"""Built-in detector backends. Each is a leaf module loaded only through its entry point (group
`towerkit.detectors` in pyproject.toml); nothing imports them by path, so OpenCV and onnxruntime load on use."""
