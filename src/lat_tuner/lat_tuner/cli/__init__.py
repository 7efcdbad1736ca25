"""Executables of the lat_tuner package (installed to ``lib/lat_tuner``)."""
