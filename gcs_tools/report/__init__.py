"""The report of a fleet run folder: ``python -m gcs_tools.report RUN``.

Writes RUN/report.html and RUN/figures/*.png from the run folder alone (and its baseline
twins RUN/twins/rough and RUN/twins/periodic when present): the paper's Figs. 5 to 9 as
this run shows them, the channel use, a metrics table beside the baselines and a "paper vs
this run" verdict per claim of the paper's section 5.

Modules: ``run_folder`` (reading), ``tables_motion`` and ``tables_links`` (the data of each
figure, pure), ``figures`` (one PNG per table), ``metrics`` and ``claims`` (the tables of
numbers), ``page`` (HTML), ``build`` (all of it in order).
"""
