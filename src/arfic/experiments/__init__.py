"""The paper's experiments (Sec. 6) as data: :mod:`arfic.experiments.paper` runs the scenario files
over sensor profiles and plants, :mod:`arfic.experiments.tables` tabulates the metrics and
:mod:`arfic.experiments.claims` checks each claim of Sec. 6 against them.  The figures, the report
and ``arfic reproduce`` are :mod:`arfic.report.reproduce` (a layer above).
"""
