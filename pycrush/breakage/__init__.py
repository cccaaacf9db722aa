"""Particle breakage: strength, criterion and replacement planning (pure numpy), and the
controller that applies them between compression chunks."""
