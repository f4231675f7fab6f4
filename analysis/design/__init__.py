"""Controller design on the analysis: gain sets and gain schedules in v_d.

* :mod:`~mjhop.analysis.design.gains`: the gains that minimise the worst nontrivial multiplier
  or the gait sensitivity norm over a speed range (:class:`Designer`, :func:`optimise`,
  :func:`verify_candidate`);
* :mod:`~mjhop.analysis.design.schedule`: a schedule with E0 following the forward kinetic
  energy, its orbits continued along it (:func:`energy_schedule`, :func:`schedule_orbits`,
  :func:`verify_schedule`);
* :mod:`~mjhop.analysis.design.feedback`: the stride feedback K(v_d) (:mod:`mjhop.feedback`) by
  bounded LQR on MuJoCo's finite-difference linearisation (:func:`design_node`, :func:`lqr`);
* :mod:`~mjhop.analysis.design.minimax`: the stride feedback's gain robust to MuJoCo and the
  reference model, the minimax of both closed loops' spectral radii (:func:`minimax`).
"""
