"""barleydem: calibrate DEM models of barley seedling stems on real engines."""

__version__ = "0.1.0"
