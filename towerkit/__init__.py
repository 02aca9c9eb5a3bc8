"""towerkit: live WGS84 positions of aircraft on final approach from fixed tower cameras.

Importing this package does no work: torch, onnxruntime and OpenCV load only when a stage that needs them is used.

Example::

    from towerkit.descriptors import Registry
    from towerkit.camera import CameraModel

    registry = Registry.default()
    airport = registry.airport("WSSS")
    camera = CameraModel.from_descriptor(registry.camera("wsss-cam1"), airport)
    u, v, z = camera.geodetic_to_pixel(1.2, 103.9, 200.0)
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
