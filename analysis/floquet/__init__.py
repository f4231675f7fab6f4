"""Periodic orbits, their monodromy and Floquet multipliers (Sec. 3.2).

* :mod:`~mjhop.analysis.floquet.orbit`: :func:`periodic_orbit` (Newton shooting on the map,
  modulo the x_A shift), :class:`Orbit`, :class:`NoOrbitError`;
* :mod:`~mjhop.analysis.floquet.monodromy`: :func:`monodromy` (central finite differences of
  the event-located map, or the reference model's saltation DP), :class:`Monodromy`;
* :mod:`~mjhop.analysis.floquet.multipliers`: :func:`analyse`, the labelled multipliers
  (trivial, controlled by eq. 28's P_sigma, internal) and the verdicts, :func:`match`;
* :mod:`~mjhop.analysis.floquet.compare`: two models side by side (:func:`compare`);
* :mod:`~mjhop.analysis.floquet.ladder`: the cross-check from soft to rigid contact
  (:func:`ladder`);
* :mod:`~mjhop.analysis.floquet.timestep`: the rigid engine's time step against the reference
  model (:func:`timestep_table`);
* :mod:`~mjhop.analysis.floquet.sweep`: speed sweeps and the stable range (:func:`sweep`,
  :func:`stable_range`);
* :mod:`~mjhop.analysis.floquet.gait_table`: the gait table ``assets/orbits.json``.
"""
