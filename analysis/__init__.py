"""The stability analyser (Sec. 3 of the paper), installed as ``mjhop.analysis``.

The subpackages are the architecture, each above the ones before it (an import goes down the
list, never up; ``tests/test_architecture.py`` checks it):

* :mod:`~mjhop.analysis.maps`: the lift-off Poincaré map protocol and its three maps: MuJoCo
  (soft contact), MuJoCo with ideal contact, and the rigid-contact reference ODE model;
* :mod:`~mjhop.analysis.floquet`: the periodic orbit, the monodromy DP, the labelled Floquet
  multipliers (eq. 28), the two-model comparison, the soft-to-rigid ladder, speed sweeps and
  the gait table;
* :mod:`~mjhop.analysis.continuation`: pseudo-arclength continuation, bifurcation tests, the
  gait as a map family, two-parameter charts and the gait's physical limits;
* :mod:`~mjhop.analysis.robustness`: disturbances, the gait sensitivity norm, mean first
  passage time, speed-step responses;
* :mod:`~mjhop.analysis.design`: gain design and gain schedules in v_d;
* :mod:`~mjhop.analysis.figures`: the pictures of all of the above;
* :mod:`~mjhop.analysis.cli`: ``mjhop-analyse``, one module per subcommand.
"""
