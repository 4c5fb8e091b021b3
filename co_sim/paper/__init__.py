"""Reproducing the paper: the claims table, the runs and ablations of ``dmp-cosim reproduce``, the linear
error dynamics and loop modes behind the predictions, and the paper's figures."""
