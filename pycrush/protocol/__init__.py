"""Oedometer test stages (prepare -> consolidate -> compress) that drive the engine."""
