"""Tools that write data the package reads: ``gain_search --write-gains`` writes ``configs/gains/*.yaml``;
``calibrate_groups`` measures the batch-group fits of Table 6; ``results_doc`` writes ``docs/results.md`` from the
result JSONs."""
