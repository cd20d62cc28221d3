"""Tools: chores on the shipped artifacts (``python -m bench``)."""
