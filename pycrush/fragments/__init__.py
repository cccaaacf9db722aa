"""Fragment configurations: Apollonian packings and user patterns (pure geometry)."""
from .apollonian import (FragmentConfiguration, apollonian_configuration, build_packing,
                         study_configuration)
from .patterns import PatternError, load_pattern
from .placement import place_fragments, random_rotations

__all__ = ["FragmentConfiguration", "apollonian_configuration", "build_packing",
           "study_configuration", "PatternError", "load_pattern", "place_fragments",
           "random_rotations"]
