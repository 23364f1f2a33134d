"""What a run writes for people and for regression tests: the JSON and HTML reports, the headline,
report comparison.
"""
