"""The simulator's stepping backends: the same stepping loop in C and in Python.

* :mod:`~mjhop.sim.backends.layout`: the structs and stepping codes both share (and the C
  header generated from them);
* :mod:`~mjhop.sim.backends.core`: the :class:`~mjhop.sim.backends.core.Core` interface and the
  C backend (``_core.c``, loaded with ctypes);
* :mod:`~mjhop.sim.backends.build`: compiling ``_core.c`` (with ``_rigid.c`` and ``_fleet.c``,
  N simulators per call on a thread pool: :mod:`mjhop.sim.fleet`) against the ``mujoco`` wheel,
  cached;
* :mod:`~mjhop.sim.backends.pycore`: the Python backend, bit-identical to the C one;
* :mod:`~mjhop.sim.backends.rigidcore` and :mod:`~mjhop.sim.backends.pyrigid`: the rigid
  contact's stance (:mod:`mjhop.sim.rigid`), in C (``_rigid.c``) and in Python, bit-identical.
"""
