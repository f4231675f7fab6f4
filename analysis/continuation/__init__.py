"""Continuation of the gait in any parameter, its bifurcations and its limits.

* :mod:`~mjhop.analysis.continuation.engine`: pseudo-arclength continuation of map fixed points
  (:func:`follow`, :class:`ContinuationSettings`, :class:`Branch`);
* :mod:`~mjhop.analysis.continuation.bifurcation`: the fold, flip and Neimark-Sacker test
  functions, located and named along a branch (:func:`diagram`);
* :mod:`~mjhop.analysis.continuation.family`: the gait as a parametrised map family
  (:class:`Setting`, :func:`build_map`, :class:`GaitFamily`);
* :mod:`~mjhop.analysis.continuation.branches`: from a known orbit to any setting
  (:func:`orbit_at`, :func:`homotopy`) and along a parameter (:func:`run_requests`);
* :mod:`~mjhop.analysis.continuation.chart`: two-parameter stability charts (:func:`chart`);
* :mod:`~mjhop.analysis.continuation.limits`: the physical bounds a branch can end at
  (:func:`stride_limits`).
"""
