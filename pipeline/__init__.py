"""Pipeline stages (one module each, `python -m pipeline.<stage>`) and the pieces they share."""
