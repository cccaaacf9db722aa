"""Files of a run: atomic HDF5 tables, contact files, dump readers."""
