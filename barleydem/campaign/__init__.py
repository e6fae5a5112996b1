"""A calibration campaign on disk: its runs, tables and records, and where its runs go.

:mod:`.campaign` (:class:`~.campaign.Campaign`: the frozen scenario, stage designs, runs,
results, resume), :mod:`.batch` (a batch of runs under the failure policy), :mod:`.files`
(``designs/NN_stage.csv`` and ``results.csv``), :mod:`.hashes` (content hashes of the results
read), :mod:`.records` (what the campaign stores and returns), :mod:`.identity` (the scenario's
hash, derived seeds, parameter limits) and :mod:`.executors` (local threads or a Dask cluster).
"""
