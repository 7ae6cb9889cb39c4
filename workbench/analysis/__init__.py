"""Analysis of plants and runs: metrics of a result, linear reports, closed-loop stability, reduction reports."""
