"""rfworld: simulated people in furnished rooms, seen by an FMCW radar.

The stages are subpackages and data flows one way through them:
``rfworld.sim`` -> ``rfworld.rf_render`` -> ``rfworld.datasets`` -> ``rfworld.learning``.
``rfworld.pipeline`` drives the first three to write a corpus; ``rfworld.cli`` holds the commands.
"""

__version__ = "0.1.0"
