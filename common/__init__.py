"""Shared pieces of curiosity-mapper: worlds, simulator, mapping core, CLI.

Everything more than one role needs lives here, defined once.
"""
