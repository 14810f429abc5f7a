"""Identification of the dynamic parameters from logged motion: reading and preparing logs,
the estimators (OLS, WLS, the physically consistent LMI), exciting trajectories, and the
identified model's folder.

- :mod:`~forcectrl.identification.logfile`: CSV / NPZ logs read within bounds;
- :mod:`~forcectrl.identification.logprep`: resampling, delays, offsets of real loggers;
- :mod:`~forcectrl.identification.sensor`: the sensor description of a log;
- :mod:`~forcectrl.identification.observability`: the base parameters' conditioning;
- :mod:`~forcectrl.identification.identify`: the stack and the estimators
  (:func:`forcectrl.identify`);
- :mod:`~forcectrl.identification.excitation`: optimised exciting trajectories
  (:func:`forcectrl.excite`);
- :mod:`~forcectrl.identification.identified`: the identified model's spec and folder.

Imports: :mod:`forcectrl.io` and :mod:`forcectrl.model`; never the closed loop.
"""
