"""How much the gait takes: disturbances, the gait sensitivity norm, MFPT, speed steps.

* :mod:`~mjhop.analysis.robustness.disturbances`: survivable ground steps and pushes, the basin
  estimate and the GSN check, in MuJoCo (:class:`Gait`, :func:`mujoco_gait`);
* :mod:`~mjhop.analysis.robustness.gsn`: the gait sensitivity norm on the reference model
  (:func:`linear_stride_map`);
* :mod:`~mjhop.analysis.robustness.mfpt`: mean first passage time on random terrain
  (:func:`mfpt`);
* :mod:`~mjhop.analysis.robustness.step_response`: v_d step responses and their settling
  strides (:func:`step_responses`);
* :mod:`~mjhop.analysis.robustness.report`: the report of ``mjhop-analyse robustness``
  (:func:`report`).
"""
