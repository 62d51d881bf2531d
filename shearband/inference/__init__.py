"""Inference: the parameters a material's measurements imply, with their uncertainties.

``shearband fit FIT.toml --out DIR`` (:mod:`~shearband.inference.command`) and
``shearband.fit(...)`` (:func:`~shearband.inference.fit.run_fit`); docs/fitting.md.

* :mod:`~shearband.inference.spec` (the fit file), :mod:`~shearband.inference.data`
  (a data set's file), :mod:`~shearband.inference.observables` (what is compared, in
  which units), :mod:`~shearband.inference.parameters` (bounds, scales, priors);
* the models: :mod:`~shearband.inference.homogeneous` (the 0D steady state) and
  :mod:`~shearband.inference.layer` (steady runs of the layer, through the sweeps);
* :mod:`~shearband.inference.objective` (residuals, log posterior),
  :mod:`~shearband.inference.least_squares`, :mod:`~shearband.inference.mcmc`,
  :mod:`~shearband.inference.stats` (covariance, unconstrained parameters, R-hat, ESS);
* :mod:`~shearband.inference.result` (``fit.json``), :mod:`~shearband.inference.output`
  (the fit's directory and files), :mod:`~shearband.inference.synthetic` (data made by
  the model itself, for checks and examples).
"""
