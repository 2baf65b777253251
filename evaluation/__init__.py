"""Evaluation of PhaseBetween against ground truth and baselines (numpy + onnxruntime, no torch).

Offline code, never shipped: it imports ``model_runtime`` and ``training``, and neither imports it.
Used by ``tools/evaluate.py`` (one folder of BVH takes -> JSON), ``tools/eval_report.py`` (the
validation split -> docs/evaluation.md + plots), ``tools/style_report.py`` and the tests.
Modules: ``metrics`` (L2P, L2Q, NPSS, foot skate, ...), ``baselines`` (non-learned in-betweens),
``data`` (takes and test windows), ``methods`` (baselines and model
rollouts), ``scoring`` (metrics per method), ``normalisation`` (L2P statistics),
``dump`` (BVH export), ``progress`` (text progress bar), ``plots`` and ``report``; the whole-take
gap evaluation: ``gaps`` (gaps cut from every take, content groups), ``timing`` (root progress,
arrival, backtrack), ``phase_sources`` (starting phases per model method), ``whole_take`` (the
run and its summaries) and ``gap_report`` (its markdown section).
"""
