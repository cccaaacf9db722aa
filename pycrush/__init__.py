"""pycrush: DEM oedometer tests of crushable granular materials on LAMMPS."""
__version__ = "0.1.0"
