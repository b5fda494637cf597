"""The built-in retina layouts; importing this package registers them."""

from . import cone_density, from_file, log_polar, uniform  # noqa: F401
