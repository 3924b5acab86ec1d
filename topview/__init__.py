"""topview: a georeferenced bird's-eye view of road users from uncalibrated traffic CCTV."""

__version__ = "0.1.0"
