"""Executables of the lat_sim package (installed to ``lib/lat_sim``)."""
