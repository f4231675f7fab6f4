"""Pictures of runs: video, log plots and the house style they share with the analyser.

* :mod:`~mjhop.pictures.video`: ``mjhop render``, a run as a gif or mp4 (offscreen MuJoCo);
* :mod:`~mjhop.pictures.logplot`: ``mjhop plot``, a run log's quantities against time;
* :mod:`~mjhop.pictures.viewer`: ``mjhop view``, the hopper live in MuJoCo's passive viewer, or
  a log played back;
* :mod:`~mjhop.pictures.style`: the house style, and saving a figure whole.
"""
