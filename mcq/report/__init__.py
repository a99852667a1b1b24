"""The report of an experiment: its logged runs read back, the paper's figures re-drawn with
the spread over seeds, statistics per configuration and a verdict on each of the paper's
claims. ``python -m mcq.report experiment=exp3`` (see :mod:`mcq.commands.report`).

Layers: :mod:`~mcq.report.records` (pure data), :mod:`~mcq.report.claims` (pure verdicts),
:mod:`~mcq.report.figures` and :mod:`~mcq.report.html` (drawing), :mod:`~mcq.report.build`
(assembly), and at the edge :mod:`~mcq.report.runs` (reading MLflow),
:mod:`~mcq.report.tuned` (reading studies) and :mod:`~mcq.report.publish` (logging the report).
"""
