"""hrieval: automatic evaluation of robot motion planners next to a person.

See ``docs/`` and the README for the data flow: robot -> scene/perception -> collision -> planning ->
metrics -> campaign/live -> store/report -> server.
"""

__version__ = "0.1.0"
