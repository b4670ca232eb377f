"""The acquire stage's jobs: recordings written as bags with their manifest entries, and patrol loops."""
