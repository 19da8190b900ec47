"""The one impact step under every layer (issue 9).

* :mod:`dynsys.step.flight` — the closed-form flight gap (one definition; scalar,
  numpy and heyoka-expression forms) and the landing solve (monotone Newton per
  convex/concave piece, guaranteed bracket as fallback, O(1) per landing at any Γ);
* :mod:`dynsys.step.impact` — the impact law as an object (:class:`ImpactLaw`);
* :mod:`dynsys.step.kernel` — one impact-map step with its derivative (scalar);
* :mod:`dynsys.step.lanes` — the same step over many Γ lanes at once (numpy or
  ``hy.cfunc``-compiled Newton);
* :mod:`dynsys.step.limits` — the named limits of the step.

Layer: imports :mod:`dynsys.config` and :mod:`dynsys.model` only.
"""
