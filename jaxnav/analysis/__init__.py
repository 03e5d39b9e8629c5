"""Analysis of sweep outputs: comparisons with the paper, tables for manuscripts."""
