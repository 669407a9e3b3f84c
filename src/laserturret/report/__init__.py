"""The experiments' report (thesis chapter 4): trials in, figures, tables and HTML out."""
