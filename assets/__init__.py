"""Package data of mjhop, installed as ``mjhop.assets``: the MJCF ``hopper.xml`` and the gait
table ``orbits.json`` (read with :func:`mjhop.params.asset`)."""
