"""The numerical core: pure numpy/scipy/python-control, never rclpy.

Modules: :mod:`basis` (value bases), :mod:`gpi` (GPI learner), :mod:`offpolicy`
(off-policy learner), :mod:`windowing` (sub-interval bookkeeping), :mod:`detection`,
:mod:`prefilter`, :mod:`probing`, :mod:`sensor`, :mod:`lqr` (model-based references),
:mod:`controllers`, :mod:`scenario`, :mod:`runner`, :mod:`metrics`, :mod:`events`,
:mod:`errors`, :mod:`validation`.
"""
