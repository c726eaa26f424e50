"""exotune learning core: offline Mixed Q-Functionals for MyoPro threshold tuning.

Depends on numpy, torch and safetensors only and never imports ``backend``,
so it works from a notebook.  Modules, top to bottom:

* :mod:`models.episode`   - ``Episode``, the one episode type (arrays, thresholds, gains, task, flags).
* :mod:`models.config`    - ``MQFConfig`` (every hyperparameter, with source), overrides/coercion.
* :mod:`models.rewards`   - named reward functions (the paper's ``exp(-d/c)``).
* :mod:`models.data`      - ``Episode`` -> joint transitions, scaling, splits, fingerprint, ``plan_models``.
* :mod:`models.basis`     - polynomial / Legendre / Fourier bases, sampled / exact / in-support maxima.
* :mod:`models.networks`  - ``MQFNet``, the MQF as one ``torch.nn.Module``: batched coefficient networks, basis, VDN / QMIX mixer.
* :mod:`models.mqf`       - seeding, ``compute_target`` / ``compute_td_loss``, the learner, ``iter_train``.
* :mod:`models.q_readout` - static recommendation, confidence, support, alternatives, policy.
* :mod:`models.evaluation` - offline evaluation (TD error, values, per-pair checks) and the Bellman check.
* :mod:`models.fqe`       - fitted Q evaluation: the value of holding each recorded pair.
* :mod:`models.artifact`  - the bytes container (JSON manifest + safetensors).
* :mod:`models.train`     - ``fit`` / ``iter_fit`` / ``TrainedModel`` (the backend's entry points).
* :mod:`models.stats`     - the t quantile, the 95% t-interval and support clipping (every caller's).
* :mod:`models.outcomes`  - (package) movement segmentation, outcome metrics and their registry, per-pair intervals.
* :mod:`models.simulator` - the MyoPro 2 simulator, its ground truth, ``true_score``, ``sample_population``.
* :mod:`models.policy`    - the dynamic policy on a device: dwell and step limits.
* :mod:`models.ground_truth` - ground truth for validation: true pair values, regret, ``closed_loop_value``.
"""

__version__ = "0.1.0"
