"""The benchmark: the paper's tables measured on a run (``tables``) and their report (``report``)."""
