"""validation: scores a reconstruction against the truth and writes JSON and HTML reports."""
