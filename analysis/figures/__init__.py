"""The analyser's pictures, in the house style of :mod:`mjhop.pictures.style`.

* :mod:`~mjhop.analysis.figures.paper`: the paper's Fig. 3 (:func:`fig3`), the stability
  diagram of a sweep and the convergence plot of the ladder;
* :mod:`~mjhop.analysis.figures.branches`: branch diagrams and two-parameter charts;
* :mod:`~mjhop.analysis.figures.robustness`: the GSN check and the step responses;
* :mod:`~mjhop.analysis.figures.schedule`: the worst multiplier along gain schedules.
"""
