"""Analysis of run records with polars: statistics, tables, figures."""
