"""Library code of the extract stage: labelling one bag, choosing the bags, the bag ledger, splits by
world, running label statistics and the preview picks; `pipeline/extract.py` is the stage that uses them."""
